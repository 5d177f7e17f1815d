"""The flat float32 observation DroQ learns from, below both the specialist loop and the residual wrapper.

The piano env's Dict observation is flattened as concat(agent_pos, environment_state) (the RP1M vector,
``env/layout.py``); extra keys (the residual's ``prior_action``) follow in sorted order.
"""

from __future__ import annotations

from typing import Any

import numpy as np

OBS_KEYS = ("agent_pos", "environment_state")  # flat obs = concat in this order (env/layout.py)


def flatten_obs(obs: Any) -> np.ndarray:
    """The flat float32 observation: concat(agent_pos, environment_state) for the piano env's Dict obs."""
    if isinstance(obs, dict):
        keys = [k for k in OBS_KEYS if k in obs] + sorted(k for k in obs if k not in OBS_KEYS)
        return np.concatenate([np.asarray(obs[k], dtype=np.float32) for k in keys], axis=-1)
    return np.asarray(obs, dtype=np.float32)


def obs_dim_of(space) -> int:
    """Length of the flat observation for a gymnasium space (Dict spaces are flattened as above)."""
    from gymnasium import spaces

    if isinstance(space, spaces.Dict):
        return sum(int(np.prod(s.shape)) for s in space.spaces.values())
    return int(np.prod(space.shape))
