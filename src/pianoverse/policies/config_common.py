"""What every pianoverse policy config shares: LeRobot's delta indices for the windows, the AdamW preset and
the normalisation of the RP1M features.

Kept out of the dataclasses so that FMT and the U-Net baselines read their windows the same way: the
observation window is frames ``[t - n_obs_steps + 1, t]`` and the predicted chunk is actions ``[t, t + horizon)``.
"""

from __future__ import annotations

from dataclasses import dataclass

from lerobot.configs import NormalizationMode
from lerobot.optim import AdamWConfig

# EMA of weights [RP1M-paper App. C: DP-U uses EMA power 0.75; Diffusion Policy's EMAModel]; docs/references.md
EMA_POWER = 0.75
EMA_MAX_DECAY = 0.9999  # Diffusion Policy's EMAModel max_value


@dataclass
class EMAConfigMixin:
    """EMA-of-weights fields, the same (and with the same defaults) for every pianoverse policy type, so the
    {DDIM U-Net, FM U-Net, FMT} comparison compares like with like. See :mod:`pianoverse.policies.ema`."""

    use_ema: bool = True
    ema_power: float = EMA_POWER
    ema_max_decay: float = EMA_MAX_DECAY
    ema_min_decay: float = 0.0
    ema_inv_gamma: float = 1.0


class ChunkPolicyConfigMixin(EMAConfigMixin):
    """Mixed into a ``PreTrainedConfig`` dataclass with ``n_obs_steps``, ``horizon`` and ``optimizer_*`` fields."""

    n_obs_steps: int
    horizon: int
    optimizer_lr: float
    optimizer_betas: tuple[float, float]
    optimizer_eps: float
    optimizer_weight_decay: float
    optimizer_grad_clip_norm: float

    @property
    def observation_delta_indices(self) -> list[int]:
        return list(range(1 - self.n_obs_steps, 1))

    @property
    def action_delta_indices(self) -> list[int]:
        return list(range(self.horizon))

    @property
    def reward_delta_indices(self) -> None:
        return None

    def get_optimizer_preset(self) -> AdamWConfig:
        return AdamWConfig(
            lr=self.optimizer_lr,
            betas=self.optimizer_betas,
            eps=self.optimizer_eps,
            weight_decay=self.optimizer_weight_decay,
            grad_clip_norm=self.optimizer_grad_clip_norm,
        )


def default_normalization() -> dict[str, NormalizationMode]:
    """STATE mean/std; ENV identity; ACTION min/max to [-1, 1].

    ENV (goal rows, key positions, sustain) is already in [0, 1] by construction (pianoverse.env.layout); the
    goal is binary and most keys are never pressed in a small training set, so mean/std would divide an unseen
    key press by LeRobot's eps=1e-8 on an out-of-distribution song. ACTION min/max matches the N(0, I) noise
    scale and lets sampling clip to the action bounds.
    """
    return {
        "STATE": NormalizationMode.MEAN_STD,
        "ENV": NormalizationMode.IDENTITY,
        "ACTION": NormalizationMode.MIN_MAX,
    }
