# Residual DroQ on the OT-guided IK prior, one song on one CPU core.
# The executed action is clip(ik_action + scale * residual); DroQ (unchanged) learns the residual from the env's
# observation plus the IK action, starting at exactly zero (step 0 plays as the IK controller does).
# See pianoverse.rl.residual. Budget: 200k steps per song on one core.
#   pianoverse specialist train --song robopianist/CMajorScaleTwoHands \
#       --recipe recipes/specialist_residual_droq_cpu.yaml --out runs/cmajor_residual
#   pianoverse specialist train-many --songs train-12 --recipe recipes/specialist_residual_droq_cpu.yaml \
#       --workers 2 --out runs/residual_train12            # add --backend ray for a Ray cluster
# DroQ hyper-parameters: RP1M's (recipes/specialist_droq.yaml, which stays the paper's recipe) except a replay
# sized to the run, evaluation every 2.5k steps and minibatch 128 (the CPU preset of
# recipes/specialist_learning_curve.yaml). The learning curves' other columns are this file with a field flag:
# plain DroQ `--residual=null --droq.replay_size=50000`, PianoMime's scale `--residual.scale=0.03`; commands:
# experiments/specialist_curves/run.sh.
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
  scale: 0.1              # |executed - ik_action| <= 0.1 in normalised action units (docs/references.md)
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
