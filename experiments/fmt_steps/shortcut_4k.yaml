# The shortcut comparison at 4000 training steps; the figures are in docs/results/fmt_steps.md.
description: >-
  As experiments/fmt_steps/shortcut.yaml, with both checkpoints trained 4000 steps instead of 1500 (does the
  shortcut objective's few-step quality need more training than flow matching?): plain flow matching and the
  shortcut objective with 16 step-size levels, same recipe and seed, Euler at 1/2/4/8/10 steps on the card's
  3 songs. The checkpoints:
    pianoverse train recipes/train_fmt_cpu.yaml --dataset.root=runs/rp1m-plus-plus-tiny --output_dir=runs/fmt_plain_4k --steps=4000 --policy.prediction=velocity
    pianoverse train recipes/train_fmt_cpu.yaml --dataset.root=runs/rp1m-plus-plus-tiny --output_dir=runs/fmt_shortcut16_4k --steps=4000 --policy.prediction=velocity --policy.few_step=shortcut --policy.shortcut_max_steps=16
  Then:
    OMP_NUM_THREADS=1 .venv/bin/python experiments/fmt_steps/fmt_steps.py --recipe experiments/fmt_steps/shortcut_4k.yaml
policy:
  - runs/fmt_plain_4k/checkpoints/last/pretrained_model
  - runs/fmt_shortcut16_4k/checkpoints/last/pretrained_model
labels: [flow-4k, shortcut-m16-4k]
dataset: runs/rp1m-plus-plus-tiny      # the training data: offline RMS to the labels and to a 32-step Heun solve
songs: seg-2958ea084375,seg-027d184bd438,seg-b1af9512e2ff   # the card's 3 songs (in-distribution)
episodes: 2
seed: 0
workers: 1
max_steps: 200                         # 10 s of each segment, as the demo
frames: 512
out: runs/fmt_steps_shortcut_4k
variants:
  - euler:1
  - euler:2
  - euler:4
  - euler:8
  - euler:10
