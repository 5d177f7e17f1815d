"""What every pianoverse policy config shares: LeRobot's delta indices for the windows, and the AdamW preset.

Kept out of the dataclasses so that FMT and the U-Net baselines read their windows the same way: the
observation window is frames ``[t - n_obs_steps + 1, t]`` and the predicted chunk is actions ``[t, t + horizon)``.
"""

from __future__ import annotations

from lerobot.optim import AdamWConfig


class ChunkPolicyConfigMixin:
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
