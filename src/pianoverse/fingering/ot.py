"""Optimal-transport fingering: assign the keys to press to the ten fingertips, every control step.

RP1M [RP1M-paper §4.1, Eq. 1-2] drops the human fingering labels of RoboPianist and instead solves, at each
step, a minimum-cost assignment between the keys that must be down and the fingertips (each key gets exactly
one finger, each finger at most one key), with Euclidean cost, using SciPy's modified Jonker-Volgenant solver.
The reward is the mean, over the assigned pairs, of the same dm_control ``tolerance`` shaping that RoboPianist's
human-fingering reward uses [RP-code piano_with_shadow_hands.py, PR #24 ``_compute_ot_fingering_reward``].

Finger indices follow robopianist's fingering convention and :mod:`pianoverse.env.layout`: 0-4 = right thumb
.. little, 5-9 = left thumb .. little. (PR #24 stacks the left hand first; the assignment is the same set of
pairs either way, only the index labels differ.)
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from dm_control.utils.rewards import tolerance
from scipy.optimize import linear_sum_assignment

# [RP-code piano_with_shadow_hands.py] _FINGER_CLOSE_ENOUGH_TO_KEY = 0.01 m; margin = 10x that, gaussian,
# value_at_margin = 0.1 (dm_control default), i.e. r = exp(ln(0.1) * ((d - 0.01) / 0.1)^2) beyond the bound.
FINGER_CLOSE_ENOUGH_TO_KEY = 0.01
OT_MARGIN = 10 * FINGER_CLOSE_ENOUGH_TO_KEY
OT_VALUE_AT_MARGIN = 0.1
# The key target point [RP-code _compute_fingering_reward]: geom centre, z += 0.5 size_z, x += 0.35 size_x
# (the top surface, a little towards the front edge of the key).
KEY_TARGET_Z_FRACTION = 0.5
KEY_TARGET_X_FRACTION = 0.35
N_FINGERS = 10


@dataclass(frozen=True)
class Assignment:
    """One step's OT fingering: finger ``fingers[i]`` is sent to key ``keys[i]`` at ``distances[i]`` metres."""

    fingers: np.ndarray  # (m,) int, finger index 0..9
    keys: np.ndarray  # (m,) int, piano key index 0..87
    distances: np.ndarray  # (m,) float, metres

    def as_array(self) -> np.ndarray:
        """Finger -> key as a fixed (10,) int array, -1 for an idle finger (what the env puts in ``info``)."""
        out = np.full(N_FINGERS, -1, dtype=np.int64)
        out[self.fingers] = self.keys
        return out

    @property
    def total_cost(self) -> float:
        return float(self.distances.sum())


def key_target_points(key_xpos: np.ndarray, key_size: np.ndarray) -> np.ndarray:
    """(k, 3) target points on the key tops from the key geoms' world centres and half-sizes (both (k, 3))."""
    target = np.array(key_xpos, dtype=np.float64, copy=True)
    target[:, 2] += KEY_TARGET_Z_FRACTION * key_size[:, 2]
    target[:, 0] += KEY_TARGET_X_FRACTION * key_size[:, 0]
    return target


def assign(fingertips: np.ndarray, targets: np.ndarray, key_ids: np.ndarray) -> Assignment:
    """Minimum-total-distance assignment of ``targets`` (k, 3) to ``fingertips`` (10, 3).

    ``key_ids`` (k,) are the piano key indices of the targets. With more than ten keys only ten can be
    assigned; the solver picks the cheapest ten (a rectangular assignment), which is also what PR #24 does.
    """
    if len(targets) == 0:
        empty = np.zeros(0, dtype=np.int64)
        return Assignment(empty, empty, np.zeros(0))
    cost = np.linalg.norm(fingertips[:, None, :] - targets[None, :, :], axis=-1)  # (10, k)
    return assign_cost(cost, key_ids)


def assign_cost(cost: np.ndarray, key_ids: np.ndarray, distances: np.ndarray | None = None) -> Assignment:
    """The same minimum-cost assignment on a given (fingers, k) ``cost`` (e.g. distance plus penalties).

    ``distances`` (same shape) are what the :class:`Assignment` reports; by default the cost itself.
    """
    fingers, cols = linear_sum_assignment(cost)
    dist = cost if distances is None else distances
    return Assignment(
        fingers.astype(np.int64), np.asarray(key_ids)[cols].astype(np.int64), dist[fingers, cols]
    )


def ot_reward(assignment: Assignment) -> float:
    """r_OT: mean tolerance over the assigned pairs; 1.0 when no key is to be pressed [PR #24]."""
    if assignment.distances.size == 0:
        return 1.0
    rews = tolerance(
        assignment.distances,
        bounds=(0.0, FINGER_CLOSE_ENOUGH_TO_KEY),
        margin=OT_MARGIN,
        sigmoid="gaussian",
        value_at_margin=OT_VALUE_AT_MARGIN,
    )
    return float(np.mean(rews))
