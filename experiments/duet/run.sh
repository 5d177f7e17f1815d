#!/usr/bin/env bash
# The duet study (docs/results/duet.md is its output): the re-strike probe, then the robot's harmony on six held-out
# chorales and two MIDI melodies (the right hands of held-out segments), two synthetic performances each, live
# (oracle and IK players) and with the score's own timing. About 10 minutes on 2 cores.
set -euo pipefail
cd "$(dirname "$0")/../.."
mkdir -p docs/results
{ printf '# %s\n\n%s\n\n' "The duet: the robot's harmony for a melody it hears (\`experiments/duet/\`)" "Printed by \`experiments/duet/run.sh\`; the study's method is in \`experiments/duet/duet.py\`'s docstring."; python experiments/duet/duet.py --chorales 6 --midi 2 --seeds 2 --out runs/duet.json "$@"; } > docs/results/duet.md.tmp
mv docs/results/duet.md.tmp docs/results/duet.md
cat docs/results/duet.md
