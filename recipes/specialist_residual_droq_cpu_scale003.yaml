# Residual DroQ with PianoMime's residual scale, 0.03 (docs/references.md §8), for an A/B against
# recipes/specialist_residual_droq_cpu.yaml (scale 0.1). Everything else is that recipe's, line for line.
# Why: a residual trained at 0.1 uses a large part of its range (mean |residual| 0.43 of 1 along its own episode
# on seg-b8b1b8a7cf3f at 50k steps), and 4 of 12 songs ended below their IK prior at 50k steps.
#   METHODS=residual003 STEPS=50000 SONGS="seg-b8b1b8a7cf3f seg-b1af9512e2ff" recipes/specialist_residual_curves.sh
env_id: pianoverse/Piano-v0
env:
  n_steps_lookahead: 10
  gravity_compensation: true
  trim_silence: true
  stretch: 1.25
  max_episode_steps: 550
steps: 200000
seed: 0
eval_interval: 2500
eval_episodes: 1
checkpoint_interval: 10000
keep_checkpoints: 1
max_wall_time_s: 0
torch_threads: 1
bootstrap_terminal: true
residual:
  prior: ik               # pianoverse.control.ik.IKController, rebuilt from this block when the specialist loads
  scale: 0.03             # PianoMime's residual scale (docs/references.md §8); the main recipe uses 0.1
  prior_options: {}       # IKConfig fields; {} = the controller's defaults
droq:
  hidden_dims: [256, 256, 256]
  activation: gelu
  num_qs: 2
  critic_dropout: 0.01
  critic_layer_norm: true
  actor_lr: 3.0e-4
  critic_lr: 3.0e-4
  temp_lr: 3.0e-4
  batch_size: 128
  replay_size: 200000
  warmup_steps: 5000        # warm-up draws uniform residuals (actions within `scale` of the IK's)
  tau: 0.005
  init_temperature: 1.0
  target_entropy_scale: 0.5
  backup_entropy: true
  discount: 0.88
  update_interval: 2
  updates_per_interval: 1
