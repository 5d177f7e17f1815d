#!/usr/bin/env bash
# One 300-song cell of the paper-scale study (recipes/compare.yaml's FMT: fmt-base, batch 10,000, BF16) on a CUDA
# GPU, run by `pianoverse compare`, and its time per epoch (benchmarks/compare_gpu.py says how it is measured).
# Unattended, a few minutes on one H100: synthetic frames for train-300 (one episode per song), 3 epochs of them,
# one short eval. Run from the repository root on a machine with a GPU:
#   bash benchmarks/compare_gpu.sh [OUT.json]
# Needs the pianoverse venv (torch with CUDA, lerobot). Fails at once, with a message, when torch sees no GPU.
set -euo pipefail
cd "$(dirname "$0")/.."
PY="${PYTHON:-.venv/bin/python}"
OUT="${1:-benchmarks/compare_gpu.json}"
"$PY" -c "import torch, sys; sys.exit(0 if torch.cuda.is_available() else 'error: no CUDA device visible to torch')"
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv,noheader || true
export HF_HUB_OFFLINE=1 HF_DATASETS_OFFLINE=1 MUJOCO_GL="${MUJOCO_GL:-egl}" WANDB_MODE=disabled
timeout "${COMPARE_GPU_TIMEOUT_S:-480}" "$PY" benchmarks/compare_gpu.py --out "${COMPARE_GPU_OUT:-runs/compare_gpu}" --json "$OUT"
echo "numbers written to $OUT"
