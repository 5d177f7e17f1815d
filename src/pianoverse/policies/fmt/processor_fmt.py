"""Pre/post processors for ``fmt``: LeRobot's default steps (rename, batch, device, normalise / unnormalise, cpu).

The step names stay LeRobot's defaults because lerobot-train and lerobot-eval pass overrides keyed by them.
Only the statistics are conditioned (:func:`pianoverse.policies.common.floor_stats`).
"""

from __future__ import annotations

from typing import Any

import torch
from lerobot.processor import PolicyAction, PolicyProcessorPipeline, make_default_pre_post_processors

from pianoverse.policies.common import floor_stats
from pianoverse.policies.fmt.configuration_fmt import FMTConfig


def make_fmt_pre_post_processors(
    config: FMTConfig, dataset_stats: dict[str, dict[str, torch.Tensor]] | None = None
) -> tuple[
    PolicyProcessorPipeline[dict[str, Any], dict[str, Any]],
    PolicyProcessorPipeline[PolicyAction, PolicyAction],
]:
    return make_default_pre_post_processors(config, floor_stats(dataset_stats))
