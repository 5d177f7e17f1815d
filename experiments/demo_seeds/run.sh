#!/usr/bin/env bash
# The runs behind docs/results/demo.md's seed table: the shipped demo recipe (6 DAgger rounds) and the same with 2,
# over 3 seeds each, from the repo root. The 2-round folder is made first; the 6-round one starts from its dataset,
# FMT trainings and reference rows (the stages before DAgger do not depend on the number of rounds).
set -euo pipefail
cd "$(dirname "$0")/../.."
OUT=${OUT:-runs/demo_seeds}
mkdir -p "$OUT/rounds2" "$OUT/rounds6"
sed -e 's/^  rounds: 6 /  rounds: 2 /' recipes/demo.yaml > "$OUT/demo_rounds2.yaml"
.venv/bin/python experiments/demo_seeds/demo_seeds.py --recipe "$OUT/demo_rounds2.yaml" --out "$OUT/rounds2"
for d in "$OUT"/rounds2/rp1m-plus-plus-tiny "$OUT"/rounds2/eval_zero "$OUT"/rounds2/eval_ik "$OUT"/rounds2/eval_plan \
  "$OUT"/rounds2/fmt_seed*; do
  [ -e "$OUT/rounds6/$(basename "$d")" ] || cp -a "$d" "$OUT/rounds6/"
done
.venv/bin/python experiments/demo_seeds/demo_seeds.py --recipe "$OUT/demo_rounds2.yaml" --out "$OUT/rounds2" \
  --recipe recipes/demo.yaml --out "$OUT/rounds6"
