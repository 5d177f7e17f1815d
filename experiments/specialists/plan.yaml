# The plan expert measured part by part against the zero policy and the IK (key F1, onset F1, misses, start noise,
# CPU-seconds per song, control steps/s), on specialists-14 and 30 held-out ood-100 segments no option was tuned on
# (experiments/specialists/plan_study.py names the rule).
#   .venv/bin/python experiments/specialists/specialists.py --recipe experiments/specialists/plan.yaml
# Several hours on 2 shared cores; every song is cached under out/, so a rerun only does what is missing.
# The figures: docs/results/plan_expert.md.
plan: true
out: runs/bench_plan
workers: 2
iterations: 3
held_out: 30
cost_repeats: 3
