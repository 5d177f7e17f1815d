# RP1M++ tiny: the small embedded default. Builds on CPU in minutes (specialists included); the demo and the
# tests use it. Same pipeline as the paper-scale cards, with every count cut down:
#   pianoverse dataset build dataset_cards/rp1m-plus-plus-tiny --out runs/rp1m-plus-plus-tiny --workers 2
name: rp1m-plus-plus-tiny
version: 1.6.0
codebase_version: v3.0
repo_id: pianoverse/rp1m-plus-plus-tiny
description: >-
  Three short robopianist pieces played by the plan expert (computed for each song on the simulator, no
  learning), a few noisy rollouts per song and three DAgger relabelling rounds labelled by the same expert.
fps: 20
env:
  max_episode_steps: 550          # RP1M chunk length (27.5 s); these pieces are shorter
songs:
  ids:                            # pianoverse.music segment ids (content hashes) of robopianist's pieces
    - seg-2958ea084375            # CMajorChordProgressionTwoHands, 4 s
    - seg-027d184bd438            # CMajorScaleOneHand, 7.5 s
    - seg-b1af9512e2ff            # TwinkleTwinkleLittleStar, 8 s
specialists:
  plan: {}                        # the plan expert (pianoverse.control.plan), default PlanConfig; ik: {} the IK
  min_f1: 0.0
rollouts:
  per_song: 4                     # RP1M: 500
  seed: 0
  action_noise: 0.05
  deterministic: false            # (the plan expert is deterministic: the action noise varies the rollouts)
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
  rounds: 3
  episodes_per_round: 2
  # The tiny card always runs every round (a demo of the loop, not a stopping rule).
  stop_return_fraction: null
  train_on_expert: true
  seed: 0
retries: 0
parquet: compact
