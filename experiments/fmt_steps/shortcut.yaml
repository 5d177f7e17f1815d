# Flow matching against the shortcut objective; the figures are in docs/results/fmt_steps.md.
description: >-
  Few-step sampling: plain flow matching against the shortcut objective (FMTConfig.few_step), three
  fmt-cpu-small checkpoints trained with the same recipe, steps and seed on the demo's dataset, each sampled
  with Euler at 1/2/4/8/10 steps on the same 3 in-distribution songs of the card, episode seeds and dataset
  windows (offline RMS to the labels and to each policy's own 32-step Heun solve), with select_action latency
  per variant. The checkpoints:
    pianoverse train recipes/train_fmt_cpu.yaml --dataset.root=runs/rp1m-plus-plus-tiny --output_dir=runs/fmt_plain --steps=1500 --policy.prediction=velocity
    pianoverse train recipes/train_fmt_cpu.yaml --dataset.root=runs/rp1m-plus-plus-tiny --output_dir=runs/fmt_shortcut --steps=1500 --policy.prediction=velocity --policy.few_step=shortcut
    pianoverse train recipes/train_fmt_cpu.yaml --dataset.root=runs/rp1m-plus-plus-tiny --output_dir=runs/fmt_shortcut16 --steps=1500 --policy.prediction=velocity --policy.few_step=shortcut --policy.shortcut_max_steps=16
  (the third: the paper's 128 step-size levels cut to 16, i.e. 4 levels 1 .. 1/8 trained at 1500 steps instead of 7).
  (runs/rp1m-plus-plus-tiny: `pianoverse dataset build dataset_cards/rp1m-plus-plus-tiny --out runs/rp1m-plus-plus-tiny`,
  the demo's dataset). Then:
    OMP_NUM_THREADS=1 .venv/bin/python experiments/fmt_steps/fmt_steps.py --recipe experiments/fmt_steps/shortcut.yaml
policy:
  - runs/fmt_plain/checkpoints/last/pretrained_model
  - runs/fmt_shortcut/checkpoints/last/pretrained_model
  - runs/fmt_shortcut16/checkpoints/last/pretrained_model
labels: [flow, shortcut, shortcut-m16]
dataset: runs/rp1m-plus-plus-tiny      # the training data: offline RMS to the labels and to a 32-step Heun solve
songs: seg-2958ea084375,seg-027d184bd438,seg-b1af9512e2ff   # the card's 3 songs (in-distribution)
episodes: 2
seed: 0
workers: 1
max_steps: 200                         # 10 s of each segment, as the demo
frames: 512
out: runs/fmt_steps_shortcut
variants:
  - euler:1
  - euler:2
  - euler:4
  - euler:8
  - euler:10
