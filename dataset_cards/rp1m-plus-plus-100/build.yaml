# RP1M++ at CPU scale, 100 songs: the middle training set of the scaling study (recipes/compare*.yaml).
# Built on 2 cores in a few hours, resumable (rerun the same command after an interruption):
#   nice -n 5 pianoverse dataset build dataset_cards/rp1m-plus-plus-100 --out runs/datasets/rp1m-plus-plus-100 --workers 2
# Its songs are train-100 (nested: train-12 ⊂ train-100 ⊂ train-300). Every seed derives from the song id, so
# its episodes are exactly those of rp1m-plus-plus-300's first 100 songs: a study can take this slice from that
# build (select episodes by song) instead of building it.
name: rp1m-plus-plus-100
version: 2.0.0
codebase_version: v3.0
repo_id: pianoverse/rp1m-plus-plus-100
description: >-
  100 in-distribution catalogue segments (train-100) played by the plan expert from seeded random hand
  offsets with action noise, plus DAgger-relabelled rollouts of a per-song MLP student.
fps: 20
env:
  max_episode_steps: 550          # RP1M chunk length (27.5 s)
  randomize_hand_positions: true  # robopianist's seeded start: both hands shifted by U(-5, 5) cm per rollout seed
songs:
  select: train-100
specialists:
  plan: {}                        # the best expert today (pianoverse.control.plan); 1.0.0 had the IK: `ik: {}`
  min_f1: 0.0                     # keep every song and ship its F1 (RP1M keeps every agent)
rollouts:
  per_song: 2                     # RP1M: 500; 2 distinct starts per song keep a build on 2 shared cores to hours
  seed: 0
  action_noise: 0.05              # with the random start, no two rollouts are near-duplicates
  deterministic: false
relabel:
  enabled: true
  student:
    type: mlp
    hidden_dims: [256, 256]
    layer_norm: true
    activation: elu
    lr: 0.001
    batch_size: 256
    train_steps: 300
  rounds: 2                       # round 0: the fresh student; round 1: after training on expert + round 0
  episodes_per_round: 1
  stop_return_fraction: null      # always run both rounds: a fixed, predictable cost per song
  train_on_expert: true
  seed: 0
  action_noise: null              # the rollouts' 0.05 on the student's actions; each rollout seed its own start
retries: 1
parquet: compact
