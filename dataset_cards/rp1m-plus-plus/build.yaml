# RP1M++ at paper scale (OmniPianist, arXiv 2511.02504; docs/references.md §3): RP1M plus DAgger-style
# relabelling per song -- a freshly initialised student rolls out, the song's specialist labels every visited
# state, the student trains on the union, until its return approaches the expert's.
#   pianoverse dataset build dataset_cards/rp1m-plus-plus --out /data/rp1m-plus-plus --workers 64 --backend ray
# The paper gives no round count, episodes per round or stop fraction; the values below are pianoverse's.
name: rp1m-plus-plus
version: 1.0.0
codebase_version: v3.0
repo_id: pianoverse/rp1m-plus-plus
description: >-
  RP1M++ rebuilt with pianoverse: RP1M's expert rollouts plus DAgger-relabelled student trajectories.
fps: 20
env:
  max_episode_steps: 550
songs:
  select: "in"
  limit: 2089
specialists:
  train:
    recipe: recipes/specialist_droq.yaml
    steps: 8000000
    seed: 0
  min_f1: 0.0
rollouts:
  per_song: 500
  seed: 0
  action_noise: 0.0
  deterministic: false
relabel:
  enabled: true
  student:
    type: mlp                     # RP1M's BC baseline: 3x512, LayerNorm, ELU, Adam 1e-4, batch 1024
    hidden_dims: [512, 512, 512]
    layer_norm: true
    activation: elu
    lr: 0.0001
    batch_size: 1024
    train_steps: 5000
  rounds: 10                      # K (pianoverse's choice)
  episodes_per_round: 20
  stop_return_fraction: 0.9       # "until the student's return approaches the expert's"
  train_on_expert: true
  seed: 0
  action_noise: 0.05              # pianoverse's: the deterministic student's 20 rollouts of a round differ by it
retries: 2
parquet: compact
