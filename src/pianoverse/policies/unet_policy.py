"""The policy base of the U-Net baselines: the conditional 1-D U-Net on the flattened observation window, the
masked loss and the action queue. ``fm_unet`` and ``ddim_unet`` add only their objective and sampler."""

from __future__ import annotations

import torch
from lerobot.policies.pretrained import PreTrainedPolicy
from torch import Tensor

from pianoverse.env import layout
from pianoverse.policies.checkpoint import CheckedLoadingMixin
from pianoverse.policies.common import (
    ACTION_KEY,
    ActionQueues,
    ChunkedPolicyMixin,
    clips_to_unit_range,
    masked_mse,
    obs_window,
    reduce_loss,
)
from pianoverse.policies.ema import WeightsEMA, uses_ema_weights
from pianoverse.policies.unet1d import ConditionalUnet1D
from pianoverse.policies.unet_config import UNetPolicyConfigBase


class UNetPolicyBase(CheckedLoadingMixin, ChunkedPolicyMixin, PreTrainedPolicy):
    """Conditional U-Net on the flattened observation window; subclasses define the objective and sampler."""

    config_class = UNetPolicyConfigBase
    name = "unet_base"

    def __init__(self, config: UNetPolicyConfigBase, **kwargs):
        super().__init__(config)
        config.validate_features()
        self.config = config
        obs_dim = layout.AGENT_POS.size + layout.ENVIRONMENT_STATE.size
        self.unet = ConditionalUnet1D(
            layout.ACTION_DIM,
            config.n_obs_steps * obs_dim,
            config.down_dims,
            config.time_embed_dim,
            config.kernel_size,
            config.n_groups,
            getattr(config, "time_scale", 1.0),  # 1000 for flow time in [0, 1]; 1 for integer DDIM steps
        )
        self.queues = ActionQueues(config.n_obs_steps, config.n_action_steps)
        self.ema = WeightsEMA.for_policy(self, config)

    def global_cond(self, batch: dict[str, Tensor]) -> Tensor:
        state, env = obs_window(batch, self.config.n_obs_steps)
        return torch.cat([state, env], dim=-1).flatten(1)

    def training_pair(
        self, actions: Tensor, noise: Tensor, time: Tensor | None
    ) -> tuple[Tensor, Tensor, Tensor]:
        """(model input, time, regression target) for one batch."""
        raise NotImplementedError

    def sample(self, cond: Tensor, noise: Tensor, steps: int) -> Tensor:
        raise NotImplementedError

    def forward(
        self,
        batch: dict[str, Tensor],
        reduction: str = "mean",
        noise: Tensor | None = None,
        time: Tensor | None = None,
    ):
        actions = batch[ACTION_KEY]
        pad = batch.get(f"{ACTION_KEY}_is_pad")
        noise = torch.randn_like(actions) if noise is None else noise
        x, time, target = self.training_pair(actions, noise, time)
        pred = self.unet(x, time, self.global_cond(batch))
        per_sample = masked_mse(pred, target, pad)
        return reduce_loss(per_sample, pad, reduction), {
            f"{self.name}_loss": float(reduce_loss(per_sample.detach(), pad, "mean"))
        }

    @torch.no_grad()
    @uses_ema_weights
    def predict_action_chunk(
        self, batch: dict[str, Tensor], noise: Tensor | None = None, num_inference_steps: int | None = None
    ) -> Tensor:
        cond = self.global_cond(batch)
        if noise is None:
            noise = torch.randn(cond.shape[0], self.config.horizon, layout.ACTION_DIM, device=cond.device)
        chunk = self.sample(cond, noise.float(), num_inference_steps or self.config.num_inference_steps)
        return chunk.clamp(-1.0, 1.0) if clips_to_unit_range(self.config) else chunk
