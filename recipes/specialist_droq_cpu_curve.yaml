# Plain DroQ baseline of the residual-DroQ learning curves (GitHub issue 11 §3), on one core of the shared CPU box.
# RP1M's specialist (recipes/specialist_droq.yaml) with a CPU budget: 50k steps, replay sized to the run,
# evaluation every 2.5k steps (mean action, 1 episode; evaluation touches neither RNG, so it does not change
# training), minibatch 128 as in recipes/specialist_learning_curve.yaml (halves the update cost on a loaded core).
# It differs from recipes/specialist_residual_droq_cpu.yaml only by having no `residual` block.
# The commands of the curves: recipes/specialist_residual_curves.sh
env_id: pianoverse/Piano-v0
env:
  n_steps_lookahead: 10
  gravity_compensation: true
  trim_silence: true
  stretch: 1.25
  max_episode_steps: 550
steps: 50000
seed: 0
eval_interval: 2500
eval_episodes: 1
checkpoint_interval: 10000
keep_checkpoints: 1
max_wall_time_s: 0
torch_threads: 1
bootstrap_terminal: true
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
  replay_size: 50000
  warmup_steps: 5000
  tau: 0.005
  init_temperature: 1.0
  target_entropy_scale: 0.5
  backup_entropy: true
  discount: 0.88
  update_interval: 2
  updates_per_interval: 1
