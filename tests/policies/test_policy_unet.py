"""U-Net baselines: fm_unet / ddim_unet shapes and loss, the DDIM sampler, save/load."""

from __future__ import annotations

import pytest
import torch
from fixtures.policies import FEATURES

from pianoverse.env import layout
from pianoverse.policies.common import DDIMSchedule
from pianoverse.policies.ddim_unet import DDIMUNetConfig, DDIMUNetPolicy
from pianoverse.policies.fm_unet import FMUNetConfig, FMUNetPolicy
from pianoverse.policies.unet1d import ConditionalUnet1D

B, T, H, A = 2, 2, 4, layout.ACTION_DIM


pytestmark = pytest.mark.usefixtures("one_thread")


def batch() -> dict[str, torch.Tensor]:
    g = torch.Generator().manual_seed(0)
    return {
        layout.AGENT_POS.lerobot_key: torch.randn(B, T, layout.AGENT_POS.size, generator=g),
        layout.ENVIRONMENT_STATE.lerobot_key: torch.rand(B, T, layout.ENVIRONMENT_STATE.size, generator=g),
        "action": torch.rand(B, H, A, generator=g) * 2 - 1,
        "action_is_pad": torch.tensor([[False] * 4, [False, False, False, True]]),
    }


@pytest.mark.parametrize(
    ("config_cls", "policy_cls"), [(FMUNetConfig, FMUNetPolicy), (DDIMUNetConfig, DDIMUNetPolicy)]
)
def test_shapes_loss_and_save_load(tmp_path, config_cls, policy_cls):
    torch.manual_seed(0)
    policy = policy_cls(config_cls(device="cpu", down_dims=(16, 32), time_embed_dim=16, **FEATURES)).eval()
    b = batch()
    loss, info = policy.forward(b)
    per_sample, _ = policy.forward(b, reduction="none")
    assert loss.ndim == 0 and torch.isfinite(loss) and per_sample.shape == (B,)
    assert f"{policy.name}_loss" in info
    noise = torch.randn(B, H, A)
    chunk = policy.predict_action_chunk(b, noise=noise)
    assert chunk.shape == (B, H, A) and chunk.abs().max() <= 1.0  # clipped to the MIN_MAX action range
    policy.save_pretrained(tmp_path)
    loaded = policy_cls.from_pretrained(tmp_path)
    torch.testing.assert_close(loaded.predict_action_chunk(b, noise=noise), chunk)
    frame = {k: v[:, -1] for k, v in b.items() if k.startswith("observation")}
    assert policy.select_action(frame).shape == (B, A)


def test_unet_shapes_and_horizon_check():
    net = ConditionalUnet1D(action_dim=3, global_cond_dim=5, down_dims=(16, 32, 64), time_embed_dim=8)
    out = net(torch.randn(2, 8, 3), torch.rand(2), torch.randn(2, 5))
    assert out.shape == (2, 8, 3)
    with pytest.raises(ValueError, match="divisible"):
        FMUNetConfig(device="cpu", horizon=6, down_dims=(16, 32, 64))


def test_ddim_recovers_the_sample_with_an_exact_noise_model():
    """With the exact epsilon of a known x0, deterministic DDIM lands on x0 for any number of steps."""
    sched = DDIMSchedule(100, clip_sample=False)
    assert sched.timesteps(10) == [90, 80, 70, 60, 50, 40, 30, 20, 10, 0]  # diffusers' "leading" spacing
    ab = sched.alphas_cumprod
    assert torch.all(ab[1:] < ab[:-1]) and 0 < ab[-1] < ab[0] < 1
    x0 = torch.tensor([[[0.3, -0.7]]])

    def exact_eps(x, k):
        a = ab[k].view(-1, 1, 1)
        return (x - a.sqrt() * x0) / (1 - a).sqrt()

    for steps in (1, 5, 10):
        out = sched.sample(exact_eps, torch.randn(1, 1, 2), steps)
        torch.testing.assert_close(out, x0, atol=1e-4, rtol=0)
    # the forward process at step k has the right signal scale
    noisy = sched.add_noise(torch.ones(4000, 1, 1), torch.randn(4000, 1, 1), torch.full((4000,), 50))
    assert noisy.mean().item() == pytest.approx(ab[50].sqrt().item(), abs=0.05)


class ConstantNet(torch.nn.Module):
    """Stands in for the U-Net: predicts ``value`` everywhere and records its inputs."""

    def __init__(self, value: float):
        super().__init__()
        self.value, self.inputs = value, []

    def forward(self, x, t, cond):
        self.inputs.append((x.detach().clone(), t.detach().clone()))
        return torch.full_like(x, self.value)


def hand_batch() -> dict[str, torch.Tensor]:
    """Sample 0: actions 0.5, all 4 steps real. Sample 1: actions 1.0, last step padded (its action 10)."""
    b = batch()
    actions = torch.full((B, H, A), 0.5)
    actions[1] = 1.0
    actions[1, 3] = 10.0
    b["action"], b["action_is_pad"] = actions, torch.tensor([[False] * 4, [False, False, False, True]])
    return b


def test_flow_matching_loss_hand_computed():
    policy = FMUNetPolicy(FMUNetConfig(device="cpu", down_dims=(16, 32), time_embed_dim=16, **FEATURES))
    policy.unet = ConstantNet(0.1)
    noise, t = torch.full((B, H, A), -0.25), torch.tensor([0.2, 0.6])
    loss, _ = policy.forward(hand_batch(), noise=noise, time=t)
    # target a1 - a0: 0.75 (sample 0), 1.25 (sample 1); prediction 0.1 -> 0.65^2 = 0.4225 on 4 steps and
    # 1.15^2 = 1.3225 on the 3 real steps: (4 * 0.4225 + 3 * 1.3225) / 7 = 0.808214...
    assert loss.item() == pytest.approx((4 * 0.4225 + 3 * 1.3225) / 7, abs=1e-6)
    per_sample, _ = policy.forward(hand_batch(), reduction="none", noise=noise, time=t)
    torch.testing.assert_close(per_sample, torch.tensor([0.4225, 1.3225]))
    x, tt = policy.unet.inputs[0]
    assert x[0, 0, 0].item() == pytest.approx(0.8 * -0.25 + 0.2 * 0.5)  # a_t = (1 - t) a0 + t a1
    assert x[1, 0, 0].item() == pytest.approx(0.4 * -0.25 + 0.6 * 1.0) and torch.equal(tt, t)


def test_ddim_loss_hand_computed():
    import math

    policy = DDIMUNetPolicy(DDIMUNetConfig(device="cpu", down_dims=(16, 32), time_embed_dim=16, **FEATURES))
    policy.unet = ConstantNet(0.1)
    noise, k = torch.full((B, H, A), -0.25), torch.tensor([10, 50])
    loss, _ = policy.forward(hand_batch(), noise=noise, time=k)
    assert loss.item() == pytest.approx(0.35**2, abs=1e-6)  # epsilon target -0.25, prediction 0.1
    # x_k = sqrt(abar_k) a + sqrt(1 - abar_k) eps, with the cosine schedule's product telescoped by hand:
    # abar_k = f(k + 1) / f(0), f(s) = cos^2((s / 100 + 0.008) / 1.008 * pi / 2)
    f = lambda s: math.cos((s / 100 + 0.008) / 1.008 * math.pi / 2) ** 2  # noqa: E731
    x, _ = policy.unet.inputs[0]
    for i, (kk, a) in enumerate(((10, 0.5), (50, 1.0))):
        abar = f(kk + 1) / f(0)
        assert x[i, 0, 0].item() == pytest.approx(math.sqrt(abar) * a + math.sqrt(1 - abar) * -0.25, abs=1e-5)
