"""Flow-matching 1-D U-Net baseline, LeRobot policy type ``fm_unet``."""

from pianoverse.policies.fm_unet.configuration_fm_unet import FMUNetConfig
from pianoverse.policies.fm_unet.modeling_fm_unet import FMUNetPolicy
from pianoverse.policies.fm_unet.processor_fm_unet import make_fm_unet_pre_post_processors

__all__ = ["FMUNetConfig", "FMUNetPolicy", "make_fm_unet_pre_post_processors"]
