"""Pre/post processors for ``fm_unet``: LeRobot's default steps, as for ``fmt``."""

from __future__ import annotations

from typing import Any

import torch
from lerobot.processor import PolicyAction, PolicyProcessorPipeline, make_default_pre_post_processors

from pianoverse.policies.common import floor_stats
from pianoverse.policies.fm_unet.configuration_fm_unet import FMUNetConfig


def make_fm_unet_pre_post_processors(
    config: FMUNetConfig, dataset_stats: dict[str, dict[str, torch.Tensor]] | None = None
) -> tuple[
    PolicyProcessorPipeline[dict[str, Any], dict[str, Any]],
    PolicyProcessorPipeline[PolicyAction, PolicyAction],
]:
    return make_default_pre_post_processors(config, floor_stats(dataset_stats))
