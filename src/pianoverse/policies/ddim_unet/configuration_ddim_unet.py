"""``DDIMUNetConfig``: the DDIM U-Net baseline (LeRobot policy type ``ddim_unet``).

LeRobot's own ``diffusion`` policy would need the optional ``diffusers`` package (not installed with
``lerobot[dataset]``) and conditions on a different feature set, so the baseline shares the ``fm_unet``
network and inputs and swaps only the objective: DDPM noise-prediction training, deterministic DDIM sampling
[Song et al. 2021]. 100 training steps as the RP1M DP-U baseline [RP1M-paper App. C].
"""

from __future__ import annotations

from dataclasses import dataclass

from lerobot.configs import PreTrainedConfig

from pianoverse.policies.unet_config import UNetPolicyConfigBase

DPU_TRAIN_TIMESTEPS = 100  # [RP1M-paper App. C] "100 DDPM steps"


@PreTrainedConfig.register_subclass("ddim_unet")
@dataclass
class DDIMUNetConfig(UNetPolicyConfigBase):
    num_train_timesteps: int = DPU_TRAIN_TIMESTEPS

    def __post_init__(self) -> None:
        super().__post_init__()
        if not 1 <= self.num_inference_steps <= self.num_train_timesteps:
            raise ValueError("ddim_unet: need 1 <= num_inference_steps <= num_train_timesteps")
