#!/usr/bin/env bash
# Learning curves of plain vs residual DroQ (GitHub issue 11 §3) on one CPU core per run, two runs at a time.
# Plain: recipes/specialist_droq_cpu_curve.yaml; residual: recipes/specialist_residual_droq_cpu.yaml (IK prior);
# the two recipes differ only by the residual block. Every run is resumable: rerun this script to continue
# (each call gets a fresh --max-wall-time budget), or raise STEPS.
#   STEPS=50000 WALL=3500 SONGS="robopianist/CMajorScaleTwoHands seg-a9a46f03a363" recipes/specialist_residual_curves.sh
#   .venv/bin/python benchmarks/specialist_curves.py runs/curves --png runs/curves/curves.png
#   .venv/bin/python benchmarks/specialist_curves.py runs/curves --at 0 50000 200000 --table-only --markdown   # the table
# METHODS=residual runs the residual column alone (stop 21's 50k figures, one core per song):
#   METHODS=residual STEPS=50000 SONGS="robopianist/TwinkleTwinkleRousseau seg-b1af9512e2ff" recipes/specialist_residual_curves.sh
# METHODS=residual003: the same residual with PianoMime's scale 0.03 (recipes/specialist_residual_droq_cpu_scale003.yaml).
set -euo pipefail
STEPS=${STEPS:-50000}
WALL=${WALL:-3500}
SONGS=${SONGS:-"robopianist/CMajorScaleTwoHands seg-a9a46f03a363"}   # seg-a9a46f03a363: bwv190.7, an in-split segment outside train-12
OUT=${OUT:-runs/curves}
METHODS=${METHODS:-"plain residual"}
export OMP_NUM_THREADS=1 MUJOCO_GL=egl HF_HUB_OFFLINE=1 WANDB_MODE=disabled
mkdir -p "$OUT"
for song in $SONGS; do
  for method in $METHODS; do
    recipe=recipes/specialist_droq_cpu_curve.yaml
    [ "$method" = residual ] && recipe=recipes/specialist_residual_droq_cpu.yaml
    [ "$method" = residual003 ] && recipe=recipes/specialist_residual_droq_cpu_scale003.yaml
    dir="$OUT/${method}__${song//\//_}"
    resume=()
    [ -f "$dir/checkpoints/LATEST" ] && resume=(--resume)
    nice -n 5 .venv/bin/pianoverse specialist train --song "$song" --recipe "$recipe" --steps "$STEPS" \
      --max-wall-time "$WALL" --out "$dir" "${resume[@]}" > "$dir.log" 2>&1 &
  done
  wait   # plain and residual of one song run side by side under the same load
done
