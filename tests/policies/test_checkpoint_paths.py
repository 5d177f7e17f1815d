"""LAST_CHECKPOINT / LAST_TRAINING_STEP are LeRobot's own checkpoint layout, importable without torch."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

from pianoverse.policies.checkpoint import LAST, LAST_CHECKPOINT, LAST_TRAINING_STEP


def test_the_constants_are_lerobots_layout() -> None:
    from lerobot.utils import constants as c

    assert Path(c.CHECKPOINTS_DIR, c.LAST_CHECKPOINT_LINK) == LAST
    assert LAST / c.PRETRAINED_MODEL_DIR == LAST_CHECKPOINT
    assert LAST / c.TRAINING_STATE_DIR / c.TRAINING_STEP == LAST_TRAINING_STEP


def test_importing_them_loads_no_torch() -> None:
    code = (
        "import sys\n"
        "from pianoverse.policies.checkpoint import LAST_CHECKPOINT\n"
        "print([m for m in ('torch', 'lerobot') if m in sys.modules])\n"
    )
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert res.returncode == 0 and res.stdout.strip().splitlines()[-1] == "[]", res.stderr[-2000:]
