#!/usr/bin/env bash
# Run the third-party LeRobot dataset validator `lerobot-doctor check` on a dataset folder:
#   scripts/lerobot_doctor.sh DIR [extra lerobot-doctor arguments]
# lerobot-doctor pins huggingface_hub 2.x while lerobot 0.6.1 needs 1.x, so it lives in its own venv, made here on
# first use: $LEROBOT_DOCTOR_VENV (default /work/runs/doctor-venv), with a Python 3.12 (PYTHON, python3.12, pyenv).
set -euo pipefail
if [ $# -lt 1 ]; then
  echo "usage: $0 DATASET_DIR [lerobot-doctor check options]" >&2
  exit 2
fi
DIR="$1"; shift
[ -f "$DIR/meta/info.json" ] || { echo "error: $DIR: no meta/info.json, not a LeRobot dataset" >&2; exit 2; }
VERSION="${LEROBOT_DOCTOR_VERSION:-0.2.0}"
VENV="${LEROBOT_DOCTOR_VENV:-/work/runs/doctor-venv}"
STAMP="$VENV/.lerobot-doctor-$VERSION"

py312() { "$1" -c 'import sys; sys.exit(0 if sys.version_info[:2] == (3, 12) else 1)' >/dev/null 2>&1; }
find_python() {  # a pyenv shim on PATH may exist without working, so each candidate is run, not just found
  for p in "${PYTHON:-}" python3.12 "$HOME"/.pyenv/versions/3.12*/bin/python; do
    [ -n "$p" ] && py312 "$p" && { command -v "$p"; return; }
  done
}

if [ ! -f "$STAMP" ]; then
  PY="$(find_python)"
  [ -n "$PY" ] || { echo "error: no Python 3.12 found (set PYTHON=...)" >&2; exit 1; }
  echo "[lerobot-doctor] creating $VENV with $PY" >&2
  rm -rf "$VENV"
  "$PY" -m venv "$VENV"
  "$VENV/bin/pip" install -q "lerobot-doctor==$VERSION" >&2
  touch "$STAMP"
fi
exec "$VENV/bin/lerobot-doctor" check "$DIR" "$@"
