# The README's two commands. Each runs the idempotent install first (Debian packages, a Python >= 3.12, .venv).
SHELL := /bin/bash
export HF_HUB_OFFLINE := 1
export HF_DATASETS_OFFLINE := 1
export MUJOCO_GL := egl
export WANDB_MODE := disabled
PY := .venv/bin/python

.PHONY: setup demo test lint

setup:
	@bash scripts/setup.sh

## The main job: a small end-to-end run on built-in defaults (catalogue -> specialists -> RP1M++ -> FMT -> eval).
demo: setup
	@.venv/bin/pianoverse demo

## The test suite (what CI runs): lint, then pytest.
test: setup lint
	@$(PY) -m pytest -q -p no:cacheprovider

lint:
	@.venv/bin/ruff check src tests benchmarks experiments policies plugins
	@.venv/bin/ruff format --check --quiet src tests benchmarks experiments policies plugins
