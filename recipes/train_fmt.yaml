description: >-
  Paper configuration of the Flow Matching Transformer [OmniPianist, arXiv 2511.02504; docs/references.md §3]:
  fmt-base (12 layers x 12 heads x 768, attention dropout 0.1, horizons obs 2 / pred 4 / act 1), batch 10,000,
  2,000 epochs, AdamW lr 1e-4 weight decay 1e-3, BF16 autocast with FP32 attention, 10 Euler steps. Needs a GPU.
  Run:   pianoverse train recipes/train_fmt.yaml           (resume: add --resume; see the command: --dry-run)
preset: ../policies/presets/fmt-base.json
data_source: windowed           # pianoverse.data.WindowedFrames: the same windows as LeRobotDataset, from memory-mapped columns
epochs: 2000                     # steps = ceil(2000 * frames / 10000), computed from the dataset's metadata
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
  output_dir: outputs/train/fmt_base
