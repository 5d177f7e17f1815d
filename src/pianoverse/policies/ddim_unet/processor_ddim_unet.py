"""Pre/post processors for ``ddim_unet``: LeRobot's default steps, as for ``fmt``."""

from __future__ import annotations

from typing import Any

import torch
from lerobot.processor import PolicyAction, PolicyProcessorPipeline, make_default_pre_post_processors

from pianoverse.policies.common import floor_stats
from pianoverse.policies.ddim_unet.configuration_ddim_unet import DDIMUNetConfig


def make_ddim_unet_pre_post_processors(
    config: DDIMUNetConfig, dataset_stats: dict[str, dict[str, torch.Tensor]] | None = None
) -> tuple[
    PolicyProcessorPipeline[dict[str, Any], dict[str, Any]],
    PolicyProcessorPipeline[PolicyAction, PolicyAction],
]:
    return make_default_pre_post_processors(config, floor_stats(dataset_stats))
