#!/usr/bin/env bash
# The score-following and accompaniment study (docs/results/follow.md is its output): the followers, the tempo
# models, the accompanists, players who restart or skip, and the IK accompanist on five held-out ood segments
# (none of them used to choose an option). About 10 minutes on 2 cores.
set -euo pipefail
cd "$(dirname "$0")/../.."
mkdir -p docs/results
{ printf '# %s\n\n%s\n\n' "Score following and accompaniment (\`experiments/follow/\`)" "Printed by \`experiments/follow/run.sh\`; the study's method is in \`experiments/follow/follow.py\`'s docstring."; python experiments/follow/follow.py --seeds 3 \
  --held-out seg-439fcbb85d7d,seg-24d5fea830a2,seg-f6db3a516e41,seg-ed8318c98aa6,seg-95df080f9ae6 \
  --out runs/follow.json "$@"; } > docs/results/follow.md.tmp
mv docs/results/follow.md.tmp docs/results/follow.md
cat docs/results/follow.md
