"""The config base of the U-Net baselines ``fm_unet`` and ``ddim_unet`` (not a policy type itself).

Both use Chi et al.'s conditional 1-D U-Net on the same inputs as FMT (flattened observation window), with the
same horizons as FMT by default so the three policies differ only in the model and objective. Sizes and
optimiser follow the RP1M DP-U baseline [RP1M-paper App. C; docs/references.md]: U-Net [256, 512, 1024],
step embedding 256, AdamW 1e-4, weight decay 1e-6.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from lerobot.configs import NormalizationMode, PreTrainedConfig

from pianoverse.policies.common import check_layout_features
from pianoverse.policies.config_common import ChunkPolicyConfigMixin, default_normalization

# [RP1M-paper App. C] DP-U hyper-parameters
DPU_DOWN_DIMS = (256, 512, 1024)
DPU_STEP_EMBED = 256
DPU_LR, DPU_WEIGHT_DECAY = 1e-4, 1e-6


@dataclass
class UNetPolicyConfigBase(ChunkPolicyConfigMixin, PreTrainedConfig):
    """Fields shared by ``fm_unet`` and ``ddim_unet`` (not registered itself)."""

    n_obs_steps: int = 2
    horizon: int = 4
    n_action_steps: int = 1
    drop_n_last_frames: int | None = None  # None -> n_action_steps - 1 (see FMTConfig)

    down_dims: tuple[int, ...] = DPU_DOWN_DIMS
    time_embed_dim: int = DPU_STEP_EMBED
    kernel_size: int = 5
    n_groups: int = 8

    num_inference_steps: int = 10
    clip_sample: bool = True

    normalization_mapping: dict[str, NormalizationMode] = field(default_factory=default_normalization)

    optimizer_lr: float = DPU_LR
    optimizer_betas: tuple[float, float] = (0.95, 0.999)
    optimizer_eps: float = 1e-8
    optimizer_weight_decay: float = DPU_WEIGHT_DECAY
    optimizer_grad_clip_norm: float = 10.0

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.drop_n_last_frames is None:
            self.drop_n_last_frames = self.n_action_steps - 1
        self.down_dims = tuple(self.down_dims)
        scale = 2 ** (len(self.down_dims) - 1)
        if self.horizon % scale:
            raise ValueError(
                f"{self.type}: horizon {self.horizon} must be divisible by 2**(len(down_dims)-1) = {scale}"
            )
        if any(d % self.n_groups for d in self.down_dims):
            raise ValueError(
                f"{self.type}: every down_dims entry must be divisible by n_groups={self.n_groups}"
            )
        if not 1 <= self.n_action_steps <= self.horizon:
            raise ValueError(f"{self.type}: need 1 <= n_action_steps <= horizon")

    def get_scheduler_preset(self) -> None:
        return None

    def validate_features(self) -> None:
        check_layout_features(self, self.type)
