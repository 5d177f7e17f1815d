# The OmniPianist scaling study at paper scale (arXiv 2511.02504 Fig. 8/9; docs/references.md §3):
# {DDIM U-Net, FM U-Net, FMT} x training sets of 12..900 songs, trained on RP1M++, evaluated in-distribution
# and on 100 songs never trained on. Needs GPUs and the full RP1M++ build; the CPU-sized twin is compare_cpu.yaml.
#   pianoverse compare recipes/compare.yaml [--out DIR]      (resumable: finished cells are skipped)
description: OmniPianist scaling study (pianoverse rebuild)
out: outputs/compare/omnipianist
dataset:
  repo_id: pianoverse/rp1m-plus-plus      # dataset_cards/rp1m-plus-plus
models:                                   # model name -> training recipe (relative to this file)
  ddim: train_ddim.yaml
  fm_unet: train_fm_unet.yaml
  fmt: train_fmt.yaml
train_sizes:                              # nested catalogue subsets (pianoverse.music.splits): 12 c 150 c ... c 900
  - train-12
  - train-150
  - train-300
  - train-500
  - train-700
  - train-900
budget:                                   # every cell: 2,000 epochs of *its own* frames (the recipes' paper epochs;
  epochs: 2000                            #   steps = ceil(2000 * cell frames / batch size), recorded per cell)
train_overrides: {}                       # the training recipes carry the paper settings (batch, lr)
baselines: [zero, random]                # untrained reference rows on the same eval splits
eval:
  splits:
    in: train-12        # in-distribution: the 12 songs inside every training set (the paper uses ETUDE-12)
    ood: ood-100        # 100 songs no cell trains on (the paper: 100 GiantMIDI-Piano songs)
  episodes: 1
  max_steps: 550        # RP1M chunk: 27.5 s at 20 Hz
  workers: 16
  backend: local
  seed: 0
