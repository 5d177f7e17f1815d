#!/usr/bin/env bash
# fmt-base (and the U-Net baselines) on a CUDA GPU: latency per control step with 1/2/5/10 Euler steps at
# batch 1 and 64, and training throughput, in bf16 autocast with FP32 attention (the fmt-base preset's
# dtype=bfloat16; the U-Nets run float32), for each FMT inference graph (eager, the traced solve, and the solve
# compiled by torch.compile: no kernel-launch gaps between ops). Run from the repository root whenever a GPU is
# available:
#   bash benchmarks/policy_gpu.sh [OUT.json]
# Needs the pianoverse venv (torch with CUDA, lerobot). Prints markdown tables; writes JSON to $1 if given.
set -euo pipefail
cd "$(dirname "$0")/.."
PY="${PYTHON:-.venv/bin/python}"
OUT="${1:-benchmarks/policy_gpu.json}"
"$PY" -c "import torch, sys; sys.exit(0 if torch.cuda.is_available() else 'no CUDA device visible to torch')"
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv,noheader || true
export HF_HUB_OFFLINE=1
"$PY" benchmarks/policy.py --device cuda \
  --fmt-presets fmt-base \
  --latency-graphs eager trace compile \
  --baselines fm_unet ddim \
  --train-presets fmt-base fm_unet ddim \
  --train-batch "${TRAIN_BATCH:-1024}" \
  --json "$OUT"
echo "numbers written to $OUT"
