description: >-
  FMT F1 against sampler cost: one fmt-cpu-small checkpoint, every variant on the same songs and
  episode seeds; Euler at 1/2/4/10 steps, midpoint and Heun at 1-2 steps (2 velocity calls each), and the
  10-step Euler sampler with bfloat16 / float16 / int8 weights (the F1 cost of each against float32). The checkpoint
  comes from `pianoverse train recipes/train_fmt_cpu.yaml` on the dataset below (F1 at CPU scale is small; the
  offline columns compare the samplers without an expert that plays).
  Run: OMP_NUM_THREADS=1 .venv/bin/python experiments/fmt_steps/fmt_steps.py --recipe experiments/fmt_steps/fmt_steps.yaml
policy: runs/fmt_song1/checkpoints/last/pretrained_model
dataset: runs/song1                # its training data: offline RMS to a 32-step Heun solve and to the labels
songs: seg-2958ea084375            # in-distribution: the song the checkpoint was trained on
episodes: 2
seed: 0
workers: 1
frames: 512
out: runs/fmt_steps
variants:
  - euler:1
  - euler:2
  - euler:4
  - euler:10
  - midpoint:1
  - heun:1
  - euler:10:bfloat16
  - euler:10:float16
  - euler:10:int8
