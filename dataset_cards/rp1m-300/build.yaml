# RP1M at CPU scale, 300 songs: rp1m-plus-plus-300 without relabelling, the RP1M row of the scaling study.
# Built on 2 cores in a few hours, resumable (rerun the same command after an interruption):
#   nice -n 5 pianoverse dataset build dataset_cards/rp1m-300 --out runs/datasets/rp1m-300 --workers 2
# Same songs, expert, env, seeds and noise as rp1m-plus-plus-300, so its episodes are that build's expert
# episodes (label_source "expert"), frame for frame.
# Built after rp1m-plus-plus-300 on the same machine, it takes that build's finished plans from the plan cache
# ($PIANOVERSE_PLAN_CACHE) instead of planning each song again; seeding its work dir with that build's expert shards
# (copy runs/datasets/rp1m-plus-plus-300.work/songs/<song>/expert/ into runs/datasets/rp1m-300.work/songs/<song>/) also
# skips the rollouts, and the build only merges (docs/results/datasets.md).
name: rp1m-300
version: 2.0.0
codebase_version: v3.0
repo_id: pianoverse/rp1m-300
description: >-
  300 in-distribution catalogue segments (train-300) played by the plan expert from seeded random hand
  offsets with action noise (RP1M's recipe: expert rollouts only, no relabelling).
fps: 20
env:
  max_episode_steps: 550          # RP1M chunk length (27.5 s)
  randomize_hand_positions: true  # robopianist's seeded start: both hands shifted by U(-5, 5) cm per rollout seed
songs:
  select: train-300
specialists:
  plan: {}                        # the best expert today (pianoverse.control.plan); 1.0.0 had the IK: `ik: {}`
  min_f1: 0.0                     # keep every song and ship its F1 (RP1M keeps every agent)
rollouts:
  per_song: 2                     # RP1M: 500; 2 distinct starts per song keep a build on 2 shared cores to hours
  seed: 0
  action_noise: 0.05              # with the random start, no two rollouts are near-duplicates
  deterministic: false
relabel:
  enabled: false
retries: 1
parquet: compact
