# pianoverse demo: the README's main job (`make demo` = `pianoverse demo`). CPU scale, 2 cores, 9.2 minutes
# cold on an idle machine (measured 2026-12-22: FMT F1 0.44 in / 0.03 OOD); a rerun reuses every stage that is already built. Each stage is a documented command of its own:
#   pianoverse songs list --json
#   pianoverse dataset build dataset_cards/rp1m-plus-plus-tiny --out runs/demo/rp1m-plus-plus-tiny --workers 2
#   pianoverse train recipes/train_fmt_cpu.yaml --dataset.root=runs/demo/rp1m-plus-plus-tiny --output_dir=runs/demo/fmt --steps=1000
#   .venv/bin/python benchmarks/fmt_dagger.py --policy runs/demo/fmt/checkpoints/last/pretrained_model \
#       --dataset runs/demo/rp1m-plus-plus-tiny --out runs/demo/fmt_dagger --rounds 6 --workers 2   (the same
#       rounds, plus an eval per round)
#   pianoverse eval --policy runs/demo/fmt_dagger/round5 --songs <in ids>,<ood ids> --out runs/demo/eval
out: runs/demo
workers: 2
dataset_card: dataset_cards/rp1m-plus-plus-tiny   # trains its short specialists, RP1M rollouts, DAgger relabelling
train:
  recipe: recipes/train_fmt_cpu.yaml               # fmt-cpu-small
  steps: 1000                                      # then 6 DAgger rounds: seed 1000, 1000 / 1500 steps, 6 episodes
                                                   # per song: 0.405 / 0.434 (stop 28; card 1.4.0, 1 Euler step);
                                                   # before DAgger (1500 steps, lr 1e-4): ~5 min, FMT F1 0.057; 4000 ~13 min, 0.080;
                                                   # lr 1e-3 (the recipe now): 1500 steps 0.117 / 0.090 (2 seeds), 3000 steps 0.074
                                                   # card v1.3.0, 2 episodes per song: seeds 1001 / 1002 0.108 / 0.049;
                                                   # seed 1000 at 1500 / 3000 / 4500 steps 0.070 / 0.120 / 0.093
                                                   # prediction: sample (the recipe now), seeds 1000-1002:
                                                   # 0.199 / 0.147 / 0.182; seed 1000 at 3000 steps 0.138
  batch_size: 64
eval:
  ood_split: ood                                   # held-out catalogue songs (never in any training subset)
  ood_count: 2                                     # how many OOD segments
  episodes: 1
  max_steps: 200                                   # 10 s of each segment
dagger:                                            # the FMT plays, the IK labels its states, the FMT is fine-tuned
  rounds: 6                                        # (pianoverse.policy_dagger; benchmarks/fmt_dagger.py measures it
  steps: 500                                       # against the same fine-tuning without the relabelled data:
  episodes: 2                                      # recipes/fmt_dagger.sh). 0 = evaluate the FMT as trained.
  max_steps: 200                                   # Card 1.4.0, seed 1000, 1 Euler step, F1 over 6 episodes per song
                                                   # after 3 / 4 / 5 / 6 rounds: 0.282 / 0.336 / 0.361 / 0.413;
                                                   # 6 rounds of 300 steps: 0.341 (benchmarks/fmt_dagger.py)
