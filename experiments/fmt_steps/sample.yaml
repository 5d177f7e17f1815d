# Sample against velocity prediction; the figures are in docs/results/fmt_steps.md.
description: >-
  Sample prediction against velocity prediction (FMTConfig.prediction): fmt-cpu-small
  checkpoints trained with the demo's recipe, steps and seed on the demo's dataset, the net predicting the
  velocity a1 - a0 (the paper's) or the clean chunk a1, each sampled with Euler at 1/2/4/10 steps on the same
  3 in-distribution songs of the card, episode seeds and dataset windows (offline RMS to the labels and to each
  policy's own 32-step Heun solve), with select_action latency per variant. The checkpoints:
    pianoverse train recipes/train_fmt_cpu.yaml --dataset.root=runs/demo/rp1m-plus-plus-tiny --output_dir=runs/fmt_velocity --steps=1500 --policy.prediction=velocity
    pianoverse train recipes/train_fmt_cpu.yaml --dataset.root=runs/demo/rp1m-plus-plus-tiny --output_dir=runs/fmt_sample --steps=1500 --policy.prediction=sample
    pianoverse train recipes/train_fmt_cpu.yaml --dataset.root=runs/demo/rp1m-plus-plus-tiny --output_dir=runs/fmt_sample_s1001 --steps=1500 --policy.prediction=sample --seed=1001
    pianoverse train recipes/train_fmt_cpu.yaml --dataset.root=runs/demo/rp1m-plus-plus-tiny --output_dir=runs/fmt_sample_s1002 --steps=1500 --policy.prediction=sample --seed=1002
  (runs/demo/rp1m-plus-plus-tiny: the dataset `make demo` builds). Then:
    OMP_NUM_THREADS=1 .venv/bin/python experiments/fmt_steps/fmt_steps.py --recipe experiments/fmt_steps/sample.yaml
policy:
  - runs/fmt_velocity/checkpoints/last/pretrained_model
  - runs/fmt_sample/checkpoints/last/pretrained_model
  - runs/fmt_sample_s1001/checkpoints/last/pretrained_model
  - runs/fmt_sample_s1002/checkpoints/last/pretrained_model
labels: [velocity, sample, sample-s1001, sample-s1002]
dataset: runs/demo/rp1m-plus-plus-tiny  # the training data: offline RMS to the labels and to a 32-step Heun solve
songs: seg-2958ea084375,seg-027d184bd438,seg-b1af9512e2ff   # the card's 3 songs (in-distribution)
episodes: 2
seed: 0
workers: 1
max_steps: 200                         # 10 s of each segment, as the demo
frames: 512
out: runs/fmt_steps_sample
variants:
  - euler:1
  - euler:2
  - euler:4
  - euler:10
