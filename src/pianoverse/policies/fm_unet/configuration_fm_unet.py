"""``FMUNetConfig``: the flow-matching U-Net baseline (LeRobot policy type ``fm_unet``).

The shared U-Net fields (RP1M DP-U sizes) are in :mod:`pianoverse.policies.unet_config`.
"""

from __future__ import annotations

from dataclasses import dataclass

from lerobot.configs import PreTrainedConfig

from pianoverse.policies.unet_config import UNetPolicyConfigBase


@PreTrainedConfig.register_subclass("fm_unet")
@dataclass
class FMUNetConfig(UNetPolicyConfigBase):
    """Flow matching (FMT's linear path and Euler sampler) with the 1-D U-Net."""

    time_scale: float = 1000.0  # flow time in [0, 1] -> sinusoidal embedding range
