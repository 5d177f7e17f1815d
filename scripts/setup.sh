#!/usr/bin/env bash
# Idempotent install: Debian packages robopianist needs at import, a Python >= 3.12, and .venv in the repo root.
# Re-running is cheap: it skips every step whose inputs have not changed.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT"
VENV="$ROOT/.venv"
STAMP="$VENV/.pianoverse-installed"

log() { printf '\033[1m[setup]\033[0m %s\n' "$*"; }

# 1. Debian packages: portaudio (pyaudio), libfluidsynth3 (pyfluidsynth), fluidsynth CLI (audio), EGL (headless render),
#    g++ (torch inductor's C++ kernels: the FMT's inference_graph=compile).
need_apt=()
for pkg in portaudio19-dev libfluidsynth3 fluidsynth libegl1 libgl1 ffmpeg g++; do
  dpkg -s "$pkg" >/dev/null 2>&1 || need_apt+=("$pkg")
done
if [ ${#need_apt[@]} -gt 0 ]; then
  if [ "$(id -u)" -ne 0 ] && ! command -v sudo >/dev/null; then
    log "missing Debian packages: ${need_apt[*]} (run as root or install them with apt-get)"; exit 1
  fi
  SUDO=""; [ "$(id -u)" -ne 0 ] && SUDO="sudo"
  log "installing Debian packages: ${need_apt[*]}"
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends "${need_apt[@]}" >/dev/null
fi

# 2. A Python >= 3.12 (lerobot 0.6 needs it): PYTHON env var, python3.12/3.13 on PATH, system python3, then pyenv.
py_ok() { "$1" -c 'import sys; sys.exit(0 if (3,12) <= sys.version_info[:2] < (3,14) else 1)' 2>/dev/null; }
find_python() {
  local c
  for c in "${PYTHON:-}" python3.12 python3.13 python3; do
    [ -n "$c" ] && command -v "$c" >/dev/null 2>&1 && py_ok "$(command -v "$c")" && { command -v "$c"; return; }
  done
  if command -v pyenv >/dev/null 2>&1; then
    for v in $(pyenv versions --bare 2>/dev/null | grep -E '^3\.1[23]\.[0-9]+$' | sort -V); do
      c="$(pyenv root)/versions/$v/bin/python"
      py_ok "$c" && { echo "$c"; return; }
    done
  fi
  return 1
}

if [ ! -x "$VENV/bin/python" ] || ! py_ok "$VENV/bin/python"; then
  if ! PY="$(find_python)"; then
    log "ERROR: no Python 3.12 or 3.13 found (checked \$PYTHON, python3.12, python3.13, python3, pyenv versions)."
    log "Install one (e.g. 'pyenv install 3.12' or 'apt-get install python3.12-venv') and re-run."
    exit 1
  fi
  log "creating .venv with $PY ($("$PY" --version))"
  rm -rf "$VENV"
  "$PY" -m venv "$VENV"
fi

# Python headers: inductor's C++ wrapper (inference_graph=compile) builds a Python extension. pyenv builds ship them;
# a Debian system Python needs its -dev package.
include="$("$VENV/bin/python" -c 'import sysconfig; print(sysconfig.get_paths()["include"])')"
if [ ! -f "$include/Python.h" ]; then
  dev="python$("$VENV/bin/python" -c 'import sys; print(f"{sys.version_info[0]}.{sys.version_info[1]}")')-dev"
  if [ "$(id -u)" -eq 0 ] || command -v sudo >/dev/null 2>&1; then
    log "installing $dev (Python headers for torch inductor)"
    SUDO=""; [ "$(id -u)" -ne 0 ] && SUDO=sudo
    $SUDO apt-get update -qq
    DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends "$dev" >/dev/null ||
      log "warning: could not install $dev; inference_graph=compile needs Python headers"
  else
    log "warning: no Python.h in $include; inference_graph=compile needs $dev"
  fi
fi

# 3. Python packages, re-installed only when a pyproject changes.
shopt -s nullglob
want="$(cat pyproject.toml plugins/*/pyproject.toml | sha256sum | cut -d' ' -f1)"
if [ ! -f "$STAMP" ] || [ "$(cat "$STAMP")" != "$want" ]; then
  log "installing pianoverse and its LeRobot plugins into .venv (the first run downloads a CUDA torch build, ~4 GB)"
  "$VENV/bin/python" -m pip install -q --upgrade pip
  editables=(-e ".[test,ray]")
  # the LeRobot plugin shims (env + policy types) live under plugins/
  for d in plugins/lerobot_*; do [ -f "$d/pyproject.toml" ] && editables+=(-e "$d"); done
  "$VENV/bin/python" -m pip install -q "${editables[@]}"
  echo "$want" > "$STAMP"
fi
log "ready: $("$VENV/bin/python" --version), $("$VENV/bin/pianoverse" --version 2>/dev/null || echo 'pianoverse')"
