# pianoverse eval --recipe recipes/eval_offsets.yaml --policy RUN_DIR --songs SONG --out DIR   (flags override)
# A specialist's F1 as the mean of 5 episodes from robopianist's randomize_hand_positions (both hands start up to
# 5 cm off along the keys), seeds 0-4, instead of recipes/eval.yaml's one deterministic episode. The env is
# deterministic but chaotic: one episode is one sample (docs/results/eval_noise.md), so
# compare two policies here, on the same seeds (episode i of every policy starts from the same offsets).
policy: ik                   # specialist dir (a run, RUN/best), LeRobot checkpoint, zero, random or ik
songs: specialists-14        # train-12 + robopianist/CMajorScaleTwoHands + robopianist/TwinkleTwinkleRousseau
out: outputs/eval/offsets
episodes: 5                  # per song; eval_info.json's f1_episode_std and the table's "F1 SD eps" show the spread
workers: 2
seed: 0                      # episode i starts from the offsets of seed i, for every policy
env: {randomize_hand_positions: true}   # on top of a specialist's own env options (its config.json)
# every other field (batch_envs, max_steps, video, audio, device, backend) keeps its default, as in recipes/eval.yaml
