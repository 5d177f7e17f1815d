description: >-
  DDIM U-Net baseline (DDPM training, 10 DDIM steps) with the Chi et al. 1-D U-Net [256, 512, 1024] on the same inputs, horizons and data as
  recipes/train_fmt.yaml (batch 10,000, 2,000 epochs). Needs a GPU. Run: pianoverse train recipes/train_ddim.yaml
preset: ../policies/presets/ddim.json
data_source: windowed           # pianoverse.data.WindowedFrames: the same windows as LeRobotDataset, from memory-mapped columns
epochs: 2000
train:
  dataset:
    repo_id: pianoverse/rp1m-plus-plus
  policy:
    device: cuda
    push_to_hub: false
  batch_size: 10000
  num_workers: 8
  log_freq: 200
  save_freq: 5000
  seed: 1000
  output_dir: outputs/train/ddim
