# RP1M's per-song DroQ specialist (the paper-size preset; one run = 8M env steps, ~21 h per song in RP1M).
# Sources: docs/references.md §1.9 [RP1M-paper App. B.2 Table 4; RL-code sac.py; RP-paper Table 3].
#   pianoverse specialist train --song <ID> --recipe recipes/specialist_droq.yaml --out runs/<ID>
#   pianoverse specialist train-many --songs <SELECTOR> --recipe recipes/specialist_droq.yaml --workers 8 --out runs/rp1m
# Every field maps onto pianoverse.rl.specialist.SpecialistConfig (droq: DroQConfig, env: EnvOptions fields);
# a run's config.json has the same shape and can be passed back as --recipe.
env_id: pianoverse/Piano-v0
env:                        # pianoverse.env.options.EnvOptions (RP1M values; the env's reward = RP1M Eq. 3)
  n_steps_lookahead: 10     # look-ahead 10
  gravity_compensation: true
  trim_silence: true
  stretch: 1.25             # songs slowed by 25%
  max_episode_steps: 550    # 27.5 s chunks
  reduced_action_space: true
  primitive_fingertip_collisions: true
  wrong_press_termination: false
steps: 8000000
seed: 0
eval_interval: 10000        # RoboPianist: eval every 10k steps, 1 episode, mean action
eval_episodes: 1
checkpoint_interval: 100000
keep_checkpoints: 1
max_wall_time_s: 0          # no limit
torch_threads: 1
bootstrap_terminal: true    # the song's end is a time limit (dm_control discount 1), as in robopianist-rl
droq:
  hidden_dims: [256, 256, 256]
  activation: gelu
  num_qs: 2
  critic_dropout: 0.01
  critic_layer_norm: true
  actor_lr: 3.0e-4
  critic_lr: 3.0e-4
  temp_lr: 3.0e-4
  batch_size: 256
  replay_size: 1000000      # 1M x 1144 float32 = 4.6 GB (next_obs implicit, see rl/replay.py)
  warmup_steps: 5000
  tau: 0.005                # RoboPianist Table 3 / robopianist-rl; RP1M Table 4 prints "EMA 0.05" (not adopted)
  init_temperature: 1.0
  target_entropy_scale: 0.5 # target entropy = -0.5 |A|
  backup_entropy: true
  discount: 0.88            # RP1M Table 4
  update_interval: 2        # our reading of RP1M Table 4 "update interval 2": 1 update / 2 env steps (UTD 0.5)
  updates_per_interval: 1
  log_std_min: -20.0
  log_std_max: 2.0
  obs_dtype: float32
