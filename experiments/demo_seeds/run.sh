#!/usr/bin/env bash
# The runs behind docs/results/demo.md's seed table, from the repo root: the shipped demo recipe (2 DAgger rounds)
# over 3 seeds. ROUNDS6=1 adds the same recipe with 6 rounds; that folder starts from the 2-round folder's dataset,
# FMT trainings and reference rows (the stages before DAgger do not depend on the number of rounds).
set -euo pipefail
cd "$(dirname "$0")/../.."
OUT=${OUT:-runs/demo_seeds}
mkdir -p "$OUT/rounds2"
.venv/bin/python experiments/demo_seeds/demo_seeds.py --recipe recipes/demo.yaml --out "$OUT/rounds2"
if [ "${ROUNDS6:-0}" = 1 ]; then
  mkdir -p "$OUT/rounds6"
  # the copy names the card and the training recipe by absolute path: it lives outside recipes/
  sed -e 's/^  rounds: 2 /  rounds: 6 /' -e "s|^dataset_card: dataset_cards/|dataset_card: $PWD/dataset_cards/|" \
    -e "s|^  recipe: recipes/|  recipe: $PWD/recipes/|" recipes/demo.yaml > "$OUT/demo_rounds6.yaml"
  grep -q '^  rounds: 6 ' "$OUT/demo_rounds6.yaml" || { echo "recipes/demo.yaml: no '  rounds: 2 ' line" >&2; exit 1; }
  for d in "$OUT"/rounds2/rp1m-plus-plus-tiny "$OUT"/rounds2/eval_zero "$OUT"/rounds2/eval_ik \
    "$OUT"/rounds2/eval_plan "$OUT"/rounds2/fmt_seed*; do
    [ -e "$OUT/rounds6/$(basename "$d")" ] || cp -a "$d" "$OUT/rounds6/"
  done
  .venv/bin/python experiments/demo_seeds/demo_seeds.py --recipe recipes/demo.yaml --out "$OUT/rounds2" \
    --recipe "$OUT/demo_rounds6.yaml" --out "$OUT/rounds6"
fi
