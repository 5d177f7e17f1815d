# pianoverse eval --recipe recipes/eval.yaml [--policy DIR] [--songs ...]   (flags override these fields)
# Replays a policy in the MuJoCo piano env and writes eval_info.json (LeRobot's shape + piano metrics),
# report.md / report.html and plots/ into `out`.
policy: outputs/train/fmt_cpu/checkpoints/last/pretrained_model   # LeRobot checkpoint, specialist dir, zero, random
songs: train-12,ood-20       # catalogue splits (in, ood, train-N, ood-N) and/or segment ids / robopianist/<Piece> / .mid
out: outputs/eval/fmt_cpu
episodes: 1                  # per song; episode i is seeded with seed + i (the env is deterministic: a deterministic policy
                             # repeats one episode unless env sets randomize_hand_positions: true; docs/results/eval_noise.md)
workers: 2                   # one process per song at a time (pianoverse.runners)
batch_envs: 1                # > 1: batched mode, N episodes in lockstep per process, one policy call per step
backend: local               # or ray
max_steps: null              # null = the song's length, capped at RP1M's 550-step chunk (env option)
video: false                 # MP4 of episode 0 of the first `media_songs` songs (costly on CPU: ~0.4 s per frame)
audio: false                 # WAV + MIDI of what was played (FluidSynth), muxed into the MP4 when video is on
media_songs: 2
seed: 0
device: cpu
env: {}                      # pianoverse.env.options.EnvOptions fields, e.g. {stretch: 1.0}
ik: {}                       # IKConfig fields when policy is ik (--ik-options JSON), e.g. {press_lead: 2}
