# pianoverse demo: the README's main job (`make demo` = `pianoverse demo`). CPU scale, 2 cores, about 12 minutes
# cold; a rerun reuses every stage that is already built. Its figures: docs/results/demo.md. Each stage is a
# documented command of its own:
#   pianoverse songs list --json
#   pianoverse dataset build dataset_cards/rp1m-plus-plus-tiny --out runs/demo/rp1m-plus-plus-tiny --workers 2
#   pianoverse train recipes/train_fmt_cpu.yaml --dataset.root=runs/demo/rp1m-plus-plus-tiny --output_dir=runs/demo/fmt --steps=1000
#   .venv/bin/python experiments/fmt_dagger/fmt_dagger.py --policy runs/demo/fmt/checkpoints/last/pretrained_model \
#       --dataset runs/demo/rp1m-plus-plus-tiny --out runs/demo/fmt_dagger --rounds 6 --workers 2   (the same
#       rounds, plus an eval per round)
#   pianoverse eval --policy runs/demo/fmt_dagger/round5 --songs <in ids>,<ood ids> --out runs/demo/eval
out: runs/demo
workers: 2
dataset_card: dataset_cards/rp1m-plus-plus-tiny   # trains its short specialists, RP1M rollouts, DAgger relabelling
train:
  recipe: recipes/train_fmt_cpu.yaml               # fmt-cpu-small
  steps: 1000                                      # before the DAgger rounds: near 1500 steps' F1, in less time
  batch_size: 64
eval:
  ood_split: ood                                   # held-out catalogue songs (never in any training subset)
  ood_count: 2                                     # how many OOD segments
  episodes: 1
  max_steps: 200                                   # 10 s of each segment
dagger:                                            # the FMT plays, the IK labels its states, the FMT is fine-tuned
  rounds: 6                                        # (pianoverse.train.dagger): 6 play better and vary less than 2
  steps: 500                                       # fine-tuning steps per round (300 played worse)
  episodes: 2                                      # per song per round; 0 rounds = evaluate the FMT as trained
  max_steps: 200                                   # docs/results/fmt_dagger.md
