description: >-
  FM U-Net baseline (flow matching, 10 Euler steps), small U-Net [64, 128] for 2 CPU cores. Run: pianoverse train recipes/train_fm_unet_cpu.yaml
preset: ../policies/presets/fm_unet-cpu-small.json
data_source: windowed           # pianoverse.data.WindowedFrames: the same windows as LeRobotDataset, from memory-mapped columns
train:
  dataset:
    repo_id: pianoverse/rp1m-plus-plus-tiny
  policy:
    device: cpu
    push_to_hub: false
  batch_size: 64
  steps: 2000
  num_workers: 0
  log_freq: 50
  save_freq: 500
  seed: 1000
  output_dir: outputs/train/fm_unet_cpu
