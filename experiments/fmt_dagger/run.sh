#!/usr/bin/env bash
# DAgger with the FMT as the student against the same fine-tuning without relabelled data, three seeds.
# Needs `make demo` first (runs/demo: the dataset and the seed-1000 FMT), and for the other seeds (S = 1001, 1002):
#   pianoverse train recipes/train_fmt_cpu.yaml --dataset.root=runs/demo/rp1m-plus-plus-tiny \
#       --output_dir=runs/fmt_sample_sS --steps=1500 --seed=S
# Each seed: 3 rounds with relabelling, 3 rounds of the same fine-tuning on the dataset alone (--episodes 0),
# then the start and both third-round checkpoints (round2/) evaluated over 6 episodes per song. More rounds:
# --rounds 6; --workers 2 plays each round's episodes in two processes (the same result).
# The figures: docs/results/fmt_dagger.md.
set -euo pipefail
cd "$(dirname "$0")/../.."
export HF_HUB_OFFLINE=1 MUJOCO_GL=egl OMP_NUM_THREADS=1
DATA=runs/demo/rp1m-plus-plus-tiny
SONGS=seg-2958ea084375,seg-027d184bd438,seg-b1af9512e2ff
for run in demo/fmt fmt_sample_s1001 fmt_sample_s1002; do
    name=$(basename "$run")
    ckpt=runs/$run/checkpoints/last/pretrained_model
    .venv/bin/python experiments/fmt_dagger/fmt_dagger.py --policy "$ckpt" --dataset $DATA --out "runs/fmt_dagger_$name"
    .venv/bin/python experiments/fmt_dagger/fmt_dagger.py --policy "$ckpt" --dataset $DATA --out "runs/fmt_dagger_control_$name" --episodes 0
    for dir in "$ckpt" "runs/fmt_dagger_$name/round2" "runs/fmt_dagger_control_$name/round2"; do
        .venv/bin/pianoverse eval --policy "$dir" --songs $SONGS --episodes 6 --max-steps 200 \
            --out "$dir.eval6" --no-report --no-video --no-audio
    done
done
