"""OT fingering: the assignment is the true optimum, and r_OT is RoboPianist's tolerance shaping."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from pianoverse.fingering import ot


def _brute_force(cost: np.ndarray) -> float:
    """Minimum total cost over every injective key -> finger map (all keys assigned when k <= fingers)."""
    n_f, n_k = cost.shape
    if n_k <= n_f:
        return min(sum(cost[f, k] for k, f in enumerate(p)) for p in itertools.permutations(range(n_f), n_k))
    return min(sum(cost[f, k] for f, k in enumerate(p)) for p in itertools.permutations(range(n_k), n_f))


@pytest.mark.parametrize("n_fingers,n_keys", [(10, 1), (10, 2), (10, 3), (5, 4), (4, 4), (3, 5), (6, 2)])
def test_assignment_matches_brute_force(n_fingers: int, n_keys: int) -> None:
    rng = np.random.default_rng(n_fingers * 100 + n_keys)
    for _ in range(20):
        tips = rng.uniform(-0.3, 0.3, size=(n_fingers, 3))
        targets = rng.uniform(-0.3, 0.3, size=(n_keys, 3))
        key_ids = rng.choice(88, size=n_keys, replace=False)
        a = ot.assign(tips, targets, key_ids)
        cost = np.linalg.norm(tips[:, None] - targets[None], axis=-1)
        assert a.total_cost == pytest.approx(_brute_force(cost), abs=1e-12)
        assert len(a.fingers) == min(n_fingers, n_keys)
        assert len(set(a.fingers.tolist())) == len(a.fingers)  # each finger at most one key
        assert len(set(a.keys.tolist())) == len(a.keys)  # each key at most one finger
        assert set(a.keys.tolist()) <= set(key_ids.tolist())
        for f, k, d in zip(a.fingers, a.keys, a.distances, strict=True):  # distances are the real ones
            assert d == pytest.approx(np.linalg.norm(tips[f] - targets[list(key_ids).index(k)]))


def test_nearest_finger_wins_and_as_array() -> None:
    tips = np.zeros((10, 3))
    tips[:, 0] = np.arange(10) * 0.1  # fingers on a line, 10 cm apart
    targets = np.array([[0.31, 0, 0], [0.69, 0, 0]])
    a = ot.assign(tips, targets, np.array([40, 52]))
    assert dict(zip(a.fingers.tolist(), a.keys.tolist(), strict=True)) == {3: 40, 7: 52}
    arr = a.as_array()
    assert arr.shape == (10,) and arr[3] == 40 and arr[7] == 52 and (np.delete(arr, [3, 7]) == -1).all()


def test_reward_hand_computed() -> None:
    # d <= 1 cm -> 1; d = 1 cm + margin (10 cm) -> value_at_margin 0.1; gaussian in between.
    def expected(d: float) -> float:
        if d <= 0.01:
            return 1.0
        return math.exp(math.log(0.1) * ((d - 0.01) / 0.1) ** 2)

    dists = np.array([0.005, 0.11, 0.04])
    a = ot.Assignment(np.array([0, 1, 2]), np.array([10, 11, 12]), dists)
    want = np.mean([expected(d) for d in dists])
    assert ot.ot_reward(a) == pytest.approx(want, rel=1e-12)
    assert expected(0.11) == pytest.approx(0.1)
    assert ot.ot_reward(ot.assign(np.zeros((10, 3)), np.zeros((0, 3)), np.zeros(0, dtype=int))) == 1.0


def test_key_target_points() -> None:
    xpos = np.array([[1.0, 2.0, 3.0]])
    size = np.array([[0.1, 0.2, 0.3]])
    np.testing.assert_allclose(ot.key_target_points(xpos, size), [[1.035, 2.0, 3.15]])
    np.testing.assert_allclose(xpos, [[1.0, 2.0, 3.0]])  # input untouched
