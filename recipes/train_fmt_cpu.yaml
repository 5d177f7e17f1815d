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
  batch_size: 64
  steps: 2000
  num_workers: 0                 # spawned workers re-import torch + lerobot: slower than in-process on 2 cores
  log_freq: 50
  save_freq: 500
  seed: 1000
  output_dir: outputs/train/fmt_cpu
