"""DDIM 1-D U-Net baseline, LeRobot policy type ``ddim_unet``."""

from pianoverse.policies.ddim_unet.configuration_ddim_unet import DDIMUNetConfig
from pianoverse.policies.ddim_unet.modeling_ddim_unet import DDIMUNetPolicy
from pianoverse.policies.ddim_unet.processor_ddim_unet import make_ddim_unet_pre_post_processors

__all__ = ["DDIMUNetConfig", "DDIMUNetPolicy", "make_ddim_unet_pre_post_processors"]
