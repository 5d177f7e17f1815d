# The scaling study's one-seed pass: every row of recipes/compare_scale_cpu.yaml once (FMT at 12 / 100 / 300
# songs, FM U-Net and DDIM at 300, FMT on the RP1M twin at 300; the 12-song FMT cells over their 3 seeds, which cost
# minutes), with the same datasets, budget, eval and output folder. The full recipe run afterwards skips these cells
# and trains only the 300-song seeds 1001 / 1002, so this is its first part, not a different study:
#   pianoverse compare recipes/compare_scale_cpu_seed1000.yaml    (rerun to resume)
#   pianoverse compare recipes/compare_scale_cpu.yaml             (the rest: 4 cells, about 1.5 h on 2 free cores)
# Budget (rates as in compare_scale_cpu.yaml): frames per epoch 3 x 21k + 176k + 3 x 530k + 265k, about 2.1M, about
# 3,000 CPU-s an epoch; 3 epochs plus 9 evaluations (about 150 CPU-s each) about 2.9 h of CPU at these rates, about 2 h on 2 free
# cores (the longest cells go first, so the two slots finish together).
description: OmniPianist scaling study at CPU scale, one seed per row (RP1M++ 12 / 100 / 300 songs, RP1M twin)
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
  - {models: [fmt], sizes: [train-12], seeds: [1000, 1001, 1002]}
  - {models: [fmt], sizes: [train-100, train-300], seeds: [1000]}
  - {models: [fm_unet, ddim], sizes: [train-300], seeds: [1000]}
  - {models: [fmt], datasets: [rp1m], sizes: [train-300], seeds: [1000]}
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
