# RP1M at paper scale [RP1M-paper §4.3; docs/references.md §2.3]: ~2k song segments, one DroQ specialist
# per segment trained for 8M env steps, 500 rollouts each (~1M episodes x <=550 frames). GPU cluster only:
#   pianoverse dataset build dataset_cards/rp1m --out /data/rp1m --workers 64 --backend ray --address auto
# Songs come from the music catalogue (music21 corpus segments; Palestrina excluded for its licence) instead of
# RP1M's PIG + GiantMIDI-Piano, which do not install offline.
name: rp1m
version: 1.0.0
codebase_version: v3.0
repo_id: pianoverse/rp1m
description: >-
  RP1M rebuilt with pianoverse: one RL specialist per song segment, 500 rollouts each, LeRobot v3.0.
fps: 20
env:
  max_episode_steps: 550          # 27.5 s chunks [RP1M-paper §4.3]
songs:
  select: "in"                    # in-distribution segments of pianoverse.music.catalog() (OOD held out)
  limit: 2089                     # RP1M/OmniPianist: 2089 agents [OP-notes]
specialists:
  train:
    recipe: recipes/specialist_droq.yaml   # RP1M DroQ [RP1M-paper App. B.2 Table 4]
    steps: 8000000                         # 8M env steps per agent
    seed: 0
  min_f1: 0.0                     # RP1M keeps every agent and ships its F1
rollouts:
  per_song: 500                   # [RP1M-paper §4.3]
  seed: 0
  action_noise: 0.0               # RP1M: "different seeds"
  deterministic: false
relabel:
  enabled: false
retries: 2
parquet: compact
