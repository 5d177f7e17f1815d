#!/usr/bin/env bash
# The runs behind docs/results/demo.md's seed table, from the repo root: the shipped demo recipe (6 DAgger rounds)
# over 3 seeds. ROUNDS2=1 adds the same recipe with 2 rounds; that folder starts from the 6-round folder's dataset,
# FMT trainings and reference rows (the stages before DAgger do not depend on the number of rounds).
set -euo pipefail
cd "$(dirname "$0")/../.."
OUT=${OUT:-runs/demo_seeds}
mkdir -p "$OUT/rounds6"
.venv/bin/python experiments/demo_seeds/demo_seeds.py --recipe recipes/demo.yaml --out "$OUT/rounds6"
if [ "${ROUNDS2:-0}" = 1 ]; then
  mkdir -p "$OUT/rounds2"
  # the copy names the card and the training recipe by absolute path: it lives outside recipes/
  sed -e 's/^  rounds: 6 /  rounds: 2 /' -e "s|^dataset_card: dataset_cards/|dataset_card: $PWD/dataset_cards/|" \
    -e "s|^  recipe: recipes/|  recipe: $PWD/recipes/|" recipes/demo.yaml > "$OUT/demo_rounds2.yaml"
  grep -q '^  rounds: 2 ' "$OUT/demo_rounds2.yaml" || { echo "recipes/demo.yaml: no '  rounds: 6 ' line" >&2; exit 1; }
  for d in "$OUT"/rounds6/rp1m-plus-plus-tiny "$OUT"/rounds6/eval_zero "$OUT"/rounds6/eval_ik \
    "$OUT"/rounds6/eval_plan "$OUT"/rounds6/fmt_seed*; do
    [ -e "$OUT/rounds2/$(basename "$d")" ] || cp -a "$d" "$OUT/rounds2/"
  done
  .venv/bin/python experiments/demo_seeds/demo_seeds.py --recipe recipes/demo.yaml --out "$OUT/rounds6" \
    --recipe "$OUT/demo_rounds2.yaml" --out "$OUT/rounds2"
fi
