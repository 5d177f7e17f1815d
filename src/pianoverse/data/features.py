"""The one definition of the RP1M / RP1M++ LeRobot v3.0 features (frames) and the per-episode side table.

Frames (one row per control step ``t``, LeRobot ``features`` dict, LeRobot 0.6 dataset v3.0 format):

* ``observation.state`` (76) and ``observation.environment_state`` (1068): the env's Dict observation at ``t``,
  named per dimension by :mod:`pianoverse.env.layout`.
* ``action`` (39): the action in [-1, 1] a policy is trained to output -- in *every* episode the specialist's
  clean **mean action** at that state: for expert rollouts the mean of the action it sampled, for
  ``label_source == "relabel"`` episodes its label of the student-visited state (DAgger).
* ``executed_action`` (39): the action that was actually sent to the env at ``t`` (and so produced
  ``next.reward`` and the next frame): for expert rollouts the specialist's sampled action plus the rollout's
  Gaussian ``action_noise``, for relabelled episodes the student's action.
* ``next.reward`` / ``next.done``: the reward after the executed action and the end-of-episode flag.
* ``next.reward_terms`` (5): the unweighted RP1M reward terms of Eq. 3 (OT, press, sustain, collision, energy).
* ``next.ot_assignment`` (10): the OT fingering after the step, key index per fingertip, -1 when free.

LeRobot's episodes parquet has fixed columns, so what is known about an episode (song, specialist, seed, F1,
label source, ...) lives in ``meta/pianoverse_episodes.parquet``, one row per ``episode_index``; LeRobot
ignores unknown files under ``meta/``.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from pianoverse.env import layout

FPS = layout.CONTROL_HZ
ROBOT_TYPE = "robopianist_shadow_hands"
CODEBASE_VERSION = "v3.0"
REWARD_TERMS = ("ot", "press", "sustain", "collision", "energy")  # RP1M Eq. 3 [RP1M-paper App. B.1]
N_FINGERS = layout.N_FINGERTIPS
FREE_FINGER = -1

STATE = layout.AGENT_POS.lerobot_key
ENV_STATE = layout.ENVIRONMENT_STATE.lerobot_key
ACTION = "action"
EXECUTED_ACTION = (
    "executed_action"  # not "action.*": LeRobot would take any key starting "action" as an output
)
REWARD = "next.reward"
DONE = "next.done"
REWARD_TERMS_KEY = "next.reward_terms"
OT_ASSIGNMENT = "next.ot_assignment"

EPISODES_TABLE = "meta/pianoverse_episodes.parquet"
CHECKSUMS_FILE = "meta/pianoverse_checksums.json"
BUILD_FILE = "meta/pianoverse_build.json"
LABEL_SOURCES = ("expert", "relabel")


def action_names() -> list[str]:
    """robopianist's action order: right hand (19), left hand (19), sustain -- see ``before_step``."""
    per_hand = (layout.ACTION_DIM - 1) // 2
    return [f"rh_a{i:02d}" for i in range(per_hand)] + [f"lh_a{i:02d}" for i in range(per_hand)] + ["sustain"]


def dataset_features() -> dict[str, dict[str, Any]]:
    """LeRobot ``features`` for ``LeRobotDataset.create`` (the index columns are added by LeRobot)."""
    return {
        STATE: {"dtype": "float32", "shape": (layout.AGENT_POS.size,), "names": layout.AGENT_POS.names()},
        ENV_STATE: {
            "dtype": "float32",
            "shape": (layout.ENVIRONMENT_STATE.size,),
            "names": layout.ENVIRONMENT_STATE.names(),
        },
        ACTION: {"dtype": "float32", "shape": (layout.ACTION_DIM,), "names": action_names()},
        EXECUTED_ACTION: {"dtype": "float32", "shape": (layout.ACTION_DIM,), "names": action_names()},
        REWARD: {"dtype": "float32", "shape": (1,), "names": None},
        DONE: {"dtype": "bool", "shape": (1,), "names": None},
        REWARD_TERMS_KEY: {"dtype": "float32", "shape": (len(REWARD_TERMS),), "names": list(REWARD_TERMS)},
        OT_ASSIGNMENT: {
            "dtype": "int16",
            "shape": (N_FINGERS,),
            "names": [f"finger{i}" for i in range(N_FINGERS)],
        },
    }


def episode_arrays_spec() -> dict[str, tuple[np.dtype, tuple[int, ...]]]:
    """dtype and per-frame shape of each frame array of an episode (what a shard holds)."""
    return {k: (np.dtype(v["dtype"]), tuple(v["shape"])) for k, v in dataset_features().items()}


# The per-episode side table: column -> (arrow type name, meaning). Metric columns come from pianoverse.metrics.
EPISODE_COLUMNS: dict[str, tuple[str, str]] = {
    "episode_index": ("int64", "LeRobot episode index (row order)"),
    "song_id": ("string", "segment id / task string of the song (also the LeRobot task)"),
    "specialist_id": (
        "string",
        "where the expert came from: local dir name, Hub id or 'train:<recipe>@<steps>'",
    ),
    "label_source": ("string", "'expert' (specialist rollout) or 'relabel' (student states, expert labels)"),
    "relabel_round": ("int64", "DAgger round for relabel episodes, -1 for expert rollouts"),
    "rollout_index": ("int64", "index of the rollout within its song and round"),
    "rollout_seed": ("int64", "env reset seed and the seed of the action-noise generator"),
    "action_noise": ("float64", "std of the Gaussian noise added to the executed action"),
    "length": ("int64", "frames"),
    "return": ("float64", "sum of next.reward"),
    "precision": ("float64", "per-step key precision (RoboPianist)"),
    "recall": ("float64", "per-step key recall"),
    "f1": ("float64", "per-step key F1 of the executed actions"),
    "sustain_f1": ("float64", "per-step sustain F1"),
    "onset_precision": ("float64", "note-onset precision (pianoverse.metrics)"),
    "onset_recall": ("float64", "note-onset recall"),
    "onset_f1": ("float64", "note-onset F1"),
}
