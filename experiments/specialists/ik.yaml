# The specialists that need no learning: zero policy vs the IK specialist, per song (key F1, onset
# F1, wall time), on train-12 + robopianist/CMajorScaleTwoHands + robopianist/TwinkleTwinkleRousseau and the
# first 10 held-out ood-100 segments (never used for tuning), then the IK's per-step cost beside the env alone.
#   .venv/bin/python experiments/specialists/specialists.py --recipe experiments/specialists/ik.yaml   # ~15 min, 2 cores
# Learned specialists join as columns from their `pianoverse eval` dirs (columns: {name: eval_dir}).
# The figures: docs/results/specialists.md.
out: runs/bench_specialists
workers: 2
ood: 10
max_steps: null          # whole songs
cost_steps: 150
columns: {}              # e.g. {droq-50k: runs/eval_droq_50k, residual-50k: runs/eval_residual_50k}
