# The comparison at CPU scale: same runner, same table, tiny everything. Runs end to end on 2 cores.
# Needs the tiny RP1M++ build first (run from the repo root):
#   pianoverse dataset build dataset_cards/rp1m-plus-plus-tiny --out runs/rp1m-plus-plus-tiny --workers 2
#   pianoverse compare recipes/compare_cpu.yaml
# The numbers are far below the paper's (minutes of training on 1-2 songs); they are real measurements.
description: pianoverse comparison, CPU scale (rp1m-plus-plus-tiny)
out: outputs/compare/cpu
dataset:
  repo_id: pianoverse/rp1m-plus-plus-tiny
  root: runs/rp1m-plus-plus-tiny          # relative to the working directory
models:
  ddim: train_ddim_cpu.yaml
  fm_unet: train_fm_unet_cpu.yaml
  fmt: train_fmt_cpu.yaml
train_sizes:                              # nested, like the paper's: 1 song c 2 songs (the card's segment ids)
  - name: tiny-1
    songs: [seg-027d184bd438]             # CMajorScaleOneHand
  - name: tiny-2
    songs: [seg-027d184bd438, seg-b1af9512e2ff]   # + TwinkleTwinkleLittleStar
budget:                                   # very short training: 200 optimiser steps per cell (each cell.json
  steps: 200                              #   records what that is in epochs of the cell's own frames)
train_overrides:
  save_freq: 200
  log_freq: 100
  batch_size: 32
torch_threads: 1                          # 2 threads on 2 shared cores oversubscribe: ~25x slower U-Net steps
baselines: [zero, random]                # untrained reference rows on the same eval splits
eval:
  splits:
    in: seg-027d184bd438       # CMajorScaleOneHand: in every training set
    ood: seg-2958ea084375      # CMajorChordProgressionTwoHands: in the tiny set but trained on by no cell
  episodes: 1
  max_steps: 150
  workers: 1
  seed: 0
