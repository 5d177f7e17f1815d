# A CPU learning curve: RP1M's DroQ specialist on robopianist's two-hand C-major scale, on one core (torch
# threads 1), stopped by wall time.
#
#   nohup .venv/bin/pianoverse specialist train --recipe recipes/specialist_learning_curve.yaml \
#       --out runs/learning_curve > runs/learning_curve.log 2>&1 &
# or from Python:
#   .venv/bin/python -c "from pianoverse.rl.specialist import load_recipe, train; \
#       train(load_recipe('recipes/specialist_learning_curve.yaml'), 'runs/learning_curve')"
#
# Same hyper-parameters as recipes/specialist_droq.yaml (RP1M) except: the song, a steps cap a CPU cannot
# reach, a replay sized to the cap, evaluation every 5k steps, a wall-time limit, and minibatch 128 instead of
# 256, which halves the cost of an update on a shared core.
song: robopianist/CMajorScaleTwoHands
env_id: pianoverse/Piano-v0
env:
  n_steps_lookahead: 10
  gravity_compensation: true
  trim_silence: true
  stretch: 1.25
  max_episode_steps: 550
steps: 300000
seed: 0
eval_interval: 5000
eval_episodes: 1
checkpoint_interval: 50000
keep_checkpoints: 1
max_wall_time_s: 5160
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
  replay_size: 300000
  warmup_steps: 5000
  tau: 0.005
  init_temperature: 1.0
  target_entropy_scale: 0.5
  backup_entropy: true
  discount: 0.88
  update_interval: 2
  updates_per_interval: 1
