# The scaling study's first two slices (12 / 100 songs) while rp1m-plus-plus-300 is being built: the same cells,
# budget and eval as recipes/compare_scale_cpu.yaml, on rp1m-plus-plus-100 and its RP1M twin rp1m-100 (the
# 100-song cards' episodes are the first 100 songs' episodes of the 300-song build, seed for seed). FMT at 12 and
# 100 songs over 3 seeds, FM U-Net and DDIM at 100 songs, FMT on the RP1M twin at 100 songs.
#   pianoverse dataset build dataset_cards/rp1m-plus-plus-100 --out runs/datasets/rp1m-plus-plus-100 --workers 2
#   pianoverse dataset build dataset_cards/rp1m-100 --out runs/datasets/rp1m-100 --workers 2
#   pianoverse compare recipes/compare_scale_cpu_100.yaml     (rerun to resume)
# Budget (rates as in compare_scale_cpu.yaml): frames per epoch 12-song FMT 3 x 21k, 100-song FMT 3 x 176k, FM U-Net
# and DDIM 2 x 176k, the twin 88k: 1.07M, about 1,500 CPU-s an epoch; 3 epochs plus 10 evaluations (about 150 CPU-s
# each) about 1.7 h of CPU, under an hour on 2 free cores.
description: OmniPianist scaling study at CPU scale, 12 / 100 songs (RP1M++ 100, RP1M twin, 3 seeds)
out: outputs/compare/scale_cpu_100
datasets:                                  # name -> LeRobot dataset; the first is every cell group's default
  rp1m-plus-plus:
    repo_id: pianoverse/rp1m-plus-plus-100
    root: runs/datasets/rp1m-plus-plus-100 # relative to the working directory (or: --dataset-root NAME=DIR)
    kind: rp1m-plus-plus
  rp1m:
    repo_id: pianoverse/rp1m-100
    root: runs/datasets/rp1m-100
    kind: rp1m                             # expert rollouts only: the RP1M row of the table
models:                                    # model name -> training recipe (relative to this file)
  fmt: train_fmt_cpu.yaml
  fm_unet: train_fm_unet_cpu.yaml
  ddim: train_ddim_cpu.yaml
train_sizes:                               # nested catalogue subsets (pianoverse.music.splits): 12 c 100
  - train-12
  - train-100
cells:                                     # each group: every combination of its lists (see pianoverse compare)
  - {models: [fmt], sizes: [train-12, train-100], seeds: [1000]}     # in this order: one seed of every row first,
  - {models: [fm_unet, ddim], sizes: [train-100], seeds: [1000]}     #   so an interrupted run still has each row
  - {models: [fmt], datasets: [rp1m], sizes: [train-100], seeds: [1000]}
  - {models: [fmt], sizes: [train-12, train-100], seeds: [1001, 1002]}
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
