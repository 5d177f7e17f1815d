"""DDIM U-Net baseline: epsilon-prediction DDPM training, deterministic DDIM sampling, same U-Net as ``fm_unet``."""

from __future__ import annotations

import torch

from pianoverse.policies.common import DDIMSchedule, clips_to_unit_range
from pianoverse.policies.ddim_unet.configuration_ddim_unet import DDIMUNetConfig
from pianoverse.policies.unet_policy import UNetPolicyBase


class DDIMUNetPolicy(UNetPolicyBase):
    config_class = DDIMUNetConfig
    name = "ddim_unet"

    def __init__(self, config: DDIMUNetConfig, **kwargs):
        super().__init__(config, **kwargs)
        self.schedule = DDIMSchedule(config.num_train_timesteps, clip_sample=clips_to_unit_range(config))

    def training_pair(self, actions, noise, time):
        k = (
            torch.randint(0, self.schedule.num_train_timesteps, (actions.shape[0],), device=actions.device)
            if time is None
            else time
        )
        return self.schedule.add_noise(actions, noise, k), k, noise

    def sample(self, cond, noise, steps):
        return self.schedule.sample(lambda x, k: self.unet(x, k, cond), noise, steps)
