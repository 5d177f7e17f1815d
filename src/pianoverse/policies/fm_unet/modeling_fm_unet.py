"""U-Net baseline with flow matching (``fm_unet``); the shared network and glue are
:mod:`pianoverse.policies.unet_policy`."""

from __future__ import annotations

import torch

from pianoverse.policies.common import euler_integrate, flow_matching_pair
from pianoverse.policies.fm_unet.configuration_fm_unet import FMUNetConfig
from pianoverse.policies.unet_policy import UNetPolicyBase


class FMUNetPolicy(UNetPolicyBase):
    """Flow matching: ``a_t = (1 - t) a0 + t a1``, target ``a1 - a0``, Euler from t=0 to t=1."""

    config_class = FMUNetConfig
    name = "fm_unet"

    def training_pair(self, actions, noise, time):
        time = torch.rand(actions.shape[0], device=actions.device) if time is None else time
        x_t, target = flow_matching_pair(actions, noise, time)
        return x_t, time, target

    def sample(self, cond, noise, steps):
        return euler_integrate(lambda x, t: self.unet(x, t, cond), noise, steps)
