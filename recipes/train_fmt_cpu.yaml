description: >-
  Small Flow Matching Transformer that trains on 2 CPU cores (fmt-cpu-small: 4 layers x 4 heads x 128), same
  tokens, horizons and objective as the paper configuration. Run: pianoverse train recipes/train_fmt_cpu.yaml
preset: ../policies/presets/fmt-cpu-small.json
data_source: windowed           # pianoverse.data.WindowedFrames: the same windows as LeRobotDataset, from memory-mapped columns
train:
  dataset:
    repo_id: pianoverse/rp1m-plus-plus-tiny
  policy:
    device: cpu
    push_to_hub: false
    # A CPU budget of a few thousand steps: lr 1e-3 and no dropout instead of the paper's 1e-4 / 0.1. The net
    # predicts the clean chunk (prediction: sample) instead of the velocity (the paper's): the IK experts are
    # deterministic, so the chunk is one point per observation. What each setting measured: docs/results/fmt_cpu.md.
    prediction: sample
    # One Euler step: a sample net's single step from noise is its answer (docs/references.md §10); it plays as well
    # as ten at a fraction of the cost, which pays for the demo's DAgger rounds (docs/results/fmt_steps.md).
    num_inference_steps: 1
    optimizer_lr: 1.0e-3
    dropout: 0.0
  batch_size: 64
  steps: 2000
  num_workers: 0                 # spawned workers re-import torch + lerobot: slower than in-process on 2 cores
  log_freq: 50
  save_freq: 500
  seed: 1000
  output_dir: outputs/train/fmt_cpu
