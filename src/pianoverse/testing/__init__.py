"""Synthetic data shaped like pianoverse's, without the simulator: for tests and the benchmarks (documented API).

Not piano data. Everything here exists to exercise encodings, readers, merges and training loops fast:

* :func:`synthetic_episode`: one RP1M-shaped episode (state, environment state, action), for the writer and
  loader benchmarks and their tests;
* :func:`synthetic_work` / :func:`synthetic_dataset`: build shards and a whole merged, verified-shape RP1M++
  dataset from a dataset card, for tests of merge / verify / Hub;
* :func:`policy_dataset`: a LeRobot dataset whose actions are a fixed function of the state
  (:func:`expert_action`), so a policy learns something in a few steps;
* :func:`untrained_fmt`: an FMT checkpoint with random weights, for timing evaluation without a training run.

The first three live in :mod:`pianoverse.testing.shards`, the rest in :mod:`pianoverse.testing.policy_data`;
:mod:`pianoverse.testing.live` has a fake clock and a mido-like port for the live paths.
"""

from __future__ import annotations

from pianoverse.testing.policy_data import (
    FPS,
    GOAL_DENSITY,
    expert_action,
    policy_dataset,
    policy_episode,
    policy_features,
    untrained_fmt,
)
from pianoverse.testing.shards import synthetic_dataset, synthetic_episode, synthetic_work

__all__ = [
    "FPS",
    "GOAL_DENSITY",
    "expert_action",
    "policy_dataset",
    "policy_episode",
    "policy_features",
    "synthetic_dataset",
    "synthetic_episode",
    "synthetic_work",
    "untrained_fmt",
]
