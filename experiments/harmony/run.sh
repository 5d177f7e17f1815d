#!/usr/bin/env bash
# The harmony study (docs/results/harmony.md is its output): 24 chord models (2 protocols x 2 architectures x
# with / without augmentation x 3 seeds), one CPU thread each, about 40 minutes on one core.
# Trained models go to runs/harmony/ (a rerun loads them instead of training again).
set -euo pipefail
cd "$(dirname "$0")/../.."
mkdir -p docs/results
python experiments/harmony/harmony.py --out runs/harmony --seeds 0 1 2 --steps 600 "$@" > docs/results/harmony.md.tmp
mv docs/results/harmony.md.tmp docs/results/harmony.md
cat docs/results/harmony.md
