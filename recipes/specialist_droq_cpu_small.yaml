# A CPU preset of the RP1M specialist for 2-core machines: same algorithm and env, a smaller budget (100k
# steps: about an hour of one core, benchmarks/specialist.py measures the rate); the replay is sized to the run
# (100k x 1144 float32 = 0.46 GB) and evaluation is more frequent to get a curve.
#   pianoverse specialist train --song robopianist/CMajorScaleTwoHands \
#       --recipe recipes/specialist_droq_cpu_small.yaml --out runs/cmajor_small
env_id: pianoverse/Piano-v0
env:
  n_steps_lookahead: 10
  gravity_compensation: true
  trim_silence: true
  stretch: 1.25
  max_episode_steps: 550
steps: 100000
seed: 0
eval_interval: 5000
eval_episodes: 1
checkpoint_interval: 20000
keep_checkpoints: 1
max_wall_time_s: 0
torch_threads: 1
bootstrap_terminal: true
droq:
  hidden_dims: [256, 256, 256]
  batch_size: 256
  replay_size: 100000
  warmup_steps: 5000
  discount: 0.88
  update_interval: 2
  updates_per_interval: 1
