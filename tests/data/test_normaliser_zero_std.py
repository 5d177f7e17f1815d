"""What every normaliser does with a dimension of zero spread, as a dataset built by the IK has one (action 38,
the sustain pedal it never presses; goal and key dims of keys a song never plays).

The policies (``fmt``, ``fm_unet``, ``ddim_unet``) normalise ``observation.state`` by mean/std, actions by
min/max and leave ``observation.environment_state`` as it is; their stats are floored first
(:func:`pianoverse.policies.common.floor_stats`). The relabel student standardises the whole observation and
centres, without scaling, a dimension that never moved in its training set.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch

from pianoverse.data import features as F
from pianoverse.env import layout

SUSTAIN = layout.ACTION_DIM - 1


def _stats() -> dict[str, dict[str, torch.Tensor]]:
    """Unit stats, except a constant state dim 0 (std 0) and a constant sustain action (min = max = -1)."""
    s, a = layout.AGENT_POS.size, layout.ACTION_DIM
    std = torch.ones(s)
    std[0] = 0.0
    lo, hi = -torch.ones(a), torch.ones(a)
    hi[SUSTAIN] = -1.0
    return {
        F.STATE: {"mean": torch.zeros(s), "std": std, "min": -torch.ones(s), "max": torch.ones(s)},
        F.ACTION: {"mean": torch.zeros(a), "std": torch.ones(a), "min": lo, "max": hi},
    }


@pytest.mark.parametrize("ptype", ["fmt", "fm_unet", "ddim_unet"])
def test_policy_normalisers_stay_finite_on_a_constant_dim(ptype: str) -> None:
    from lerobot.configs.policies import PreTrainedConfig
    from lerobot.configs.types import FeatureType, PolicyFeature
    from lerobot.policies.factory import make_pre_post_processors

    from pianoverse.policies import register_all
    from pianoverse.policies.common import MIN_NORM_SCALE

    register_all()
    cfg = PreTrainedConfig.get_choice_class(ptype)(
        device="cpu",
        input_features={
            F.STATE: PolicyFeature(FeatureType.STATE, (layout.AGENT_POS.size,)),
            F.ENV_STATE: PolicyFeature(FeatureType.ENV, (layout.ENVIRONMENT_STATE.size,)),
        },
        output_features={F.ACTION: PolicyFeature(FeatureType.ACTION, (layout.ACTION_DIM,))},
    )
    pre, post = make_pre_post_processors(cfg, dataset_stats=_stats())
    state = torch.zeros(1, layout.AGENT_POS.size)
    state[0, 0] = 0.5  # a value the constant dim never took
    env = torch.ones(1, layout.ENVIRONMENT_STATE.size)  # every goal key lit, none of which the stats saw move
    action = -torch.ones(1, layout.ACTION_DIM)
    out = pre({F.STATE: state, F.ENV_STATE: env, F.ACTION: action})
    assert torch.isfinite(out[F.STATE]).all() and float(out[F.STATE][0, 0]) == pytest.approx(
        0.5 / MIN_NORM_SCALE
    )
    assert torch.equal(out[F.ENV_STATE], env)  # identity: nothing divides the environment state
    assert torch.isfinite(out[F.ACTION]).all() and abs(float(out[F.ACTION][0, SUSTAIN])) <= 1.0
    for edge in (-1.0, 1.0):  # any sampled action maps back next to the constant sustain value
        back = post(torch.full((1, layout.ACTION_DIM), edge))
        assert torch.isfinite(back).all() and abs(float(back[0, SUSTAIN]) + 1.0) <= MIN_NORM_SCALE


def test_the_student_centres_a_dimension_that_never_moved() -> None:
    """Constant input dims are centred, not divided by a floor: an unseen value of 1 stays 1 (it was 1000)."""
    from pianoverse.data.relabel import input_scale, new_student, train_student
    from pianoverse.data.spec import StudentSpec

    cfg = StudentSpec(hidden_dims=[8], train_steps=2, batch_size=8)
    student = new_student(cfg, 0)
    n_obs = layout.AGENT_POS.size + layout.ENVIRONMENT_STATE.size
    rng = np.random.default_rng(0)
    obs = rng.normal(size=(32, n_obs)).astype(np.float32)
    obs[:, 5] = 0.25  # a dimension constant in training (a key never pressed)
    obs[:, 6] = 0.25 + 1e-5 * rng.normal(size=32)  # one that barely moves
    acts = rng.uniform(-1, 1, size=(32, layout.ACTION_DIM)).astype(np.float32)
    train_student(student, obs, acts, cfg, seed=0)
    x = torch.from_numpy(obs[:1].copy())
    x[0, 5] = x[0, 6] = 1.25
    z = (x - student.obs_mean) / student.obs_std
    assert float(z[0, 5]) == pytest.approx(1.0) and float(z[0, 6]) == pytest.approx(1.0, abs=1e-3)
    assert torch.isfinite(student(x)).all()
    np.testing.assert_array_equal(input_scale(np.array([0.0, 1e-4, 0.5], np.float32)), [1.0, 1.0, 0.5])
