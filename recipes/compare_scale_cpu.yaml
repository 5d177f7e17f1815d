# The OmniPianist scaling study (arXiv 2511.02504 Fig. 8/9; docs/references.md §3) at CPU scale, on 2 cores:
# FMT (fmt-cpu-small) trained on RP1M++ slices of 12 / 100 / 300 songs, FM U-Net and DDIM (their CPU presets) at
# 300 songs, and FMT at 300 songs on the RP1M twin (the same songs and expert rollouts, no relabelling); the 12- and
# 300-song FMT cells (RP1M++ and RP1M) over 3 seeds. Every cell: the same budget in epochs of its own frames, eval
# in-distribution on train-12 (inside every training set) and out-of-distribution on ood-100 (never trained on).
# Needs the two datasets first (dataset_cards/rp1m-plus-plus-300 and rp1m-300, built from the repo root):
#   pianoverse dataset build dataset_cards/rp1m-plus-plus-300 --out runs/datasets/rp1m-plus-plus-300 --workers 2
#   pianoverse dataset build dataset_cards/rp1m-300 --out runs/datasets/rp1m-300 --workers 2
#   pianoverse compare recipes/compare_scale_cpu.yaml      (rerun the same command to resume: finished cells are
#                                                           skipped, an interrupted one resumes from its checkpoint)
#
# The budget, and why it fits a few hours on 2 cores (rates from `benchmarks/compare_speed.py --dataset DIR`, one
# torch thread, batch 64; per CPU-second, i.e. with a core to itself):
#   training: fmt-cpu-small, fm_unet-cpu-small and ddim-cpu-small all train at about 700 frames per CPU-s.
#   frames: the cards hold 4 episodes per song (2 expert rollouts + 2 relabel rounds of 1; the RP1M twin the 2
#     expert rollouts), about 440 frames each: about 21k / 176k / 530k frames for 12 / 100 / 300 songs, 265k for the
#     twin. Cells x frames: FMT 12 x 3 seeds 63k, FMT 100 176k, FMT 300 x 3 seeds 1.59M, FM U-Net 300 530k, DDIM
#     300 530k, FMT on RP1M 300 x 3 seeds 795k: 3.7M frames per epoch of every cell, about 5,300 CPU-s.
#   E = 3 epochs: about 16k CPU-s of training, two cells at a time (parallel: 2) -> about 2.2 h on 2 free cores; a
#     300-song RP1M++ cell is about 25k steps (about 40 minutes on its core), a 12-song cell about 1,000.
#   eval: 112 episodes per cell (12 in + 100 OOD) capped at max_steps 200 (10 s of each song; the ood-100 segments
#     are 22 s): 21.9k control steps plus 112 env builds (about 1 CPU-s each), with 8 episodes stepped in lockstep
#     per policy call (batch_envs: 8, about 1.7 ms per step) about 150 CPU-s per cell; 13 evaluations (12 cells +
#     the zero baseline) about 16 minutes on 2 cores.
#   whole study: about 2.5 hours on 2 otherwise idle cores (more when other work shares them).
# To trade time for quality, change budget.epochs (training time scales with it) or drop the RP1M twin's seeds
# 1001 / 1002 (about 15 minutes).
description: OmniPianist scaling study at CPU scale (RP1M++ 12 / 100 / 300 songs, RP1M twin, 3 seeds)
out: outputs/compare/scale_cpu
datasets:                                  # name -> LeRobot dataset; the first is every cell group's default
  rp1m-plus-plus:
    repo_id: pianoverse/rp1m-plus-plus-300
    root: runs/datasets/rp1m-plus-plus-300 # relative to the working directory (or: --dataset-root NAME=DIR)
    kind: rp1m-plus-plus
  rp1m:
    repo_id: pianoverse/rp1m-300
    root: runs/datasets/rp1m-300
    kind: rp1m                             # expert rollouts only: the RP1M row of the table
models:                                    # model name -> training recipe (relative to this file)
  fmt: train_fmt_cpu.yaml
  fm_unet: train_fm_unet_cpu.yaml
  ddim: train_ddim_cpu.yaml
train_sizes:                               # nested catalogue subsets (pianoverse.music.splits): 12 c 100 c 300, the
  - train-12                               #   songs of dataset_cards/rp1m-plus-plus-100 and -300
  - train-100
  - train-300
cells:                                     # each group: every combination of its lists (see pianoverse compare)
  - {models: [fmt], sizes: [train-12, train-300], seeds: [1000, 1001, 1002]}
  - {models: [fmt], sizes: [train-100], seeds: [1000]}
  - {models: [fm_unet, ddim], sizes: [train-300], seeds: [1000]}
  - {models: [fmt], datasets: [rp1m], sizes: [train-300], seeds: [1000, 1001, 1002]}
budget:
  epochs: 3                                # of each cell's own frames (see above)
train_overrides:
  batch_size: 64
  save_freq: 2000                          # a checkpoint to resume from every 2,000 steps
  log_freq: 200
  num_workers: 0
parallel: 2                                # two cells at once, each in its own process with one torch thread
torch_threads: 1
baselines: [zero]                          # the untrained floor on the same eval splits
eval:
  splits:
    in: train-12       # in-distribution: the 12 songs inside every training set (the paper: ETUDE-12)
    ood: ood-100       # 100 catalogue songs no cell trains on (the paper: 100 GiantMIDI-Piano pieces)
  episodes: 1
  max_steps: 200       # 10 s of each song (the table's caption says so)
  batch_envs: 8        # lockstep episodes per policy call: the same numbers, less policy time per step
  workers: 1           # each cell's process evaluates itself; the two cells in flight use the two cores
  seed: 0
