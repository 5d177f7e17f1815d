"""LeRobot plugin for the U-Net baselines: registers policy types ``fm_unet`` and ``ddim_unet`` on import."""

from pianoverse.policies.ddim_unet import DDIMUNetConfig, DDIMUNetPolicy, make_ddim_unet_pre_post_processors
from pianoverse.policies.fm_unet import FMUNetConfig, FMUNetPolicy, make_fm_unet_pre_post_processors

__all__ = [
    "DDIMUNetConfig",
    "DDIMUNetPolicy",
    "FMUNetConfig",
    "FMUNetPolicy",
    "make_ddim_unet_pre_post_processors",
    "make_fm_unet_pre_post_processors",
]
