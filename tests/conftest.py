"""Shared test set-up: offline Hub, headless MuJoCo, no wandb, a plan cache of the session's own, single-threaded
torch (2-core CI machines)."""

from __future__ import annotations

import atexit
import os
import shutil
import tempfile

import pytest

os.environ.setdefault("HF_HUB_OFFLINE", "1")
os.environ.setdefault("HF_DATASETS_OFFLINE", "1")
os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("WANDB_MODE", "disabled")
os.environ.setdefault("TOKENIZERS_PARALLELISM", "false")
# Plans made by a test session are shared inside it (and its subprocesses), never with a developer's cache of plans
# made by other code.
if "PIANOVERSE_PLAN_CACHE" not in os.environ:
    os.environ["PIANOVERSE_PLAN_CACHE"] = tempfile.mkdtemp(prefix="pianoverse-plans-")
    atexit.register(shutil.rmtree, os.environ["PIANOVERSE_PLAN_CACHE"], ignore_errors=True)


@pytest.fixture
def one_thread():
    """One intra-op torch thread for the test (restored afterwards): on a shared 2-core machine more only thrash."""
    import torch

    n = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(n)
