#!/usr/bin/env bash
# DAgger with the FMT as the student against the same fine-tuning without relabelled data (issue 11 §4).
# Needs `make demo` first (runs/demo: the dataset and the seed-1000 FMT), and for the other seeds (S = 1001, 1002):
#   pianoverse train recipes/train_fmt_cpu.yaml --dataset.root=runs/demo/rp1m-plus-plus-tiny \
#       --output_dir=runs/fmt_sample_sS --steps=1500 --seed=S
# Measured 2026-12-18 (2 cores), F1 mean over the card's 3 songs, 6 episodes each, 200 steps (the last eval below):
#   seed 1000: start 0.229 | 3 rounds DAgger 0.367 | 3 rounds of the same fine-tuning, dataset only, 0.205
#   seed 1001: start 0.142 | 3 rounds DAgger 0.253 | dataset only 0.167
#   seed 1002: start 0.130 | 3 rounds DAgger 0.308 | dataset only 0.153   (runs/fmt_sample_s1002, --seed=1002)
# Per round (2 episodes per song): seed 1000 DAgger 0.198 -> 0.340 -> 0.489 -> 0.423, control -> 0.297 -> 0.122
# -> 0.218; seed 1001 DAgger 0.152 -> 0.200 -> 0.231 -> 0.233, control -> 0.233 -> 0.205 -> 0.210; seed 1002 DAgger
# 0.191 -> 0.224 -> 0.237 -> 0.285, control -> 0.201 -> 0.297 -> 0.110.
# Each run: ~5 min on 2 cores (rollouts ~35 s, 500 fine-tuning steps ~55 s, eval ~40 s per round).
# Stop 28 (card 1.4.0, recipes/train_fmt_cpu.yaml with one Euler step), 6 rounds, 6 episodes per song after the
# last round: seed 1000 (1500 FMT steps) 0.28 after 3 rounds -> 0.41 after 6 (--rounds 6), seed 1001 0.19 -> 0.37;
# --rounds 6 --steps 300: 0.34. --workers 2 plays each round's episodes in two processes (the same result).
set -euo pipefail
cd "$(dirname "$0")/.."
export HF_HUB_OFFLINE=1 MUJOCO_GL=egl OMP_NUM_THREADS=1
DATA=runs/demo/rp1m-plus-plus-tiny
SONGS=seg-2958ea084375,seg-027d184bd438,seg-b1af9512e2ff
for run in demo/fmt fmt_sample_s1001 fmt_sample_s1002; do
    name=$(basename "$run")
    ckpt=runs/$run/checkpoints/last/pretrained_model
    .venv/bin/python benchmarks/fmt_dagger.py --policy "$ckpt" --dataset $DATA --out "runs/fmt_dagger_$name"
    .venv/bin/python benchmarks/fmt_dagger.py --policy "$ckpt" --dataset $DATA --out "runs/fmt_dagger_control_$name" --episodes 0
    for dir in "$ckpt" "runs/fmt_dagger_$name/round2" "runs/fmt_dagger_control_$name/round2"; do
        .venv/bin/pianoverse eval --policy "$dir" --songs $SONGS --episodes 6 --max-steps 200 \
            --out "$dir.eval6" --no-report --no-video --no-audio
    done
done
