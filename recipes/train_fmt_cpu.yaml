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
    # A CPU budget of ~1500 steps: lr 1e-3 and no dropout instead of the paper's 1e-4 / 0.1. Measured on the tiny
    # card v1.2.0 (3 songs, 200 steps each, in-distribution F1 mean): lr 1e-4 + dropout 0.1 0.057 (1500 steps),
    # 0.080 (4000); lr 1e-3 + no dropout 0.117 and 0.090 (1500 steps, two seeds), 0.074 (3000 steps).
    # Card v1.3.0 (IK experts), 2 episodes per song: seeds 1000 / 1001 / 1002 0.070 / 0.108 / 0.049 at 1500 steps;
    # seed 1000 0.120 at 3000 and 0.093 at 4500 steps (first-action RMS to the labels 0.169 / 0.153 / 0.145).
    # The net predicts the clean chunk (prediction: sample) instead of the velocity (the paper's): the IK experts
    # are deterministic, so the chunk is one point per observation. Card v1.3.0, 1500 steps, 2 episodes per song
    # (in-distribution F1 mean), seeds 1000 / 1001 / 1002: velocity 0.081 / 0.108 / 0.049 (seed 1000 rerun
    # 2026-12-18; the others from stop 19), sample 0.199 / 0.147 / 0.182. recipes/fmt_steps_sample.yaml.
    # With sample: 3000 steps 0.138, horizon 1 0.154 (seed 1000); n_obs_steps 1 0.231 / 0.092 / 0.088 (3 seeds).
    prediction: sample
    # One Euler step: a sample net's single step from noise is its answer (docs/references.md §10). Same 3 seeds,
    # in-distribution F1 mean at 1 / 2 / 4 / 10 steps 0.191 / 0.162 / 0.140 / 0.181 (recipes/fmt_steps_sample.yaml);
    # 5.0 ms per select_action against 34.7 ms for 10 steps on one core, which pays for the demo's DAgger rounds.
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
