"""EMA of weights for every policy type: one option with one default, Diffusion Policy's decay schedule,
advanced by lerobot-train's own ``update_policy`` (it calls ``policy.update()``), used at inference, saved."""

from __future__ import annotations

import dataclasses

import pytest
import torch
from fixtures.policies import FEATURES
from safetensors import safe_open

from pianoverse.env import layout
from pianoverse.policies.ddim_unet import DDIMUNetConfig, DDIMUNetPolicy
from pianoverse.policies.fm_unet import FMUNetConfig, FMUNetPolicy
from pianoverse.policies.fmt import FMTConfig, FMTPolicy

B, T, H, A = 2, 2, 4, layout.ACTION_DIM
SMALL = {
    "fmt": (FMTConfig, FMTPolicy, {"dim": 32, "n_layers": 1, "n_heads": 4}),
    "fm_unet": (FMUNetConfig, FMUNetPolicy, {"down_dims": (16, 32), "time_embed_dim": 16}),
    "ddim_unet": (DDIMUNetConfig, DDIMUNetPolicy, {"down_dims": (16, 32), "time_embed_dim": 16}),
}
EMA_FIELDS = ("use_ema", "ema_power", "ema_max_decay", "ema_min_decay", "ema_inv_gamma")


pytestmark = pytest.mark.usefixtures("one_thread")


def make(kind: str, **kw):
    cfg_cls, pol_cls, size = SMALL[kind]
    torch.manual_seed(0)
    return pol_cls(cfg_cls(device="cpu", **FEATURES, **size, **kw))


def batch(seed: int = 0) -> dict[str, torch.Tensor]:
    g = torch.Generator().manual_seed(seed)
    return {
        layout.AGENT_POS.lerobot_key: torch.randn(B, T, layout.AGENT_POS.size, generator=g),
        layout.ENVIRONMENT_STATE.lerobot_key: torch.rand(B, T, layout.ENVIRONMENT_STATE.size, generator=g),
        "action": torch.rand(B, H, A, generator=g) * 2 - 1,
        "action_is_pad": torch.zeros(B, H, dtype=torch.bool),
    }


def lerobot_steps(policy, n: int) -> None:
    """``n`` optimiser steps through lerobot-train's own ``update_policy`` (the function its loop calls)."""
    from accelerate import Accelerator
    from lerobot.scripts.lerobot_train import update_policy
    from lerobot.utils.logging_utils import AverageMeter, MetricsTracker

    acc = Accelerator(cpu=True)
    opt = torch.optim.AdamW(policy.get_optim_params(), lr=1e-2)
    meters = {k: AverageMeter(k, ":.3f") for k in ("loss", "grad_norm", "lr", "update_s", "dataloading_s")}
    tracker = MetricsTracker(B, 100, 1, meters)
    for i in range(n):
        update_policy(tracker, policy, batch(i), opt, grad_clip_norm=10.0, accelerator=acc)


def test_every_policy_type_has_the_same_ema_option_and_default() -> None:
    defaults = {
        kind: {f: getattr(c(device="cpu"), f) for f in EMA_FIELDS} for kind, (c, _, _) in SMALL.items()
    }
    assert defaults["fmt"] == defaults["fm_unet"] == defaults["ddim_unet"]
    assert defaults["fmt"]["use_ema"] is True and defaults["fmt"]["ema_power"] == 0.75  # RP1M's DP-U
    for kind in SMALL:
        assert make(kind).ema is not None and make(kind, use_ema=False).ema is None
        assert {f.name for f in dataclasses.fields(SMALL[kind][0])} >= set(EMA_FIELDS)


def test_decay_is_diffusion_policys_schedule() -> None:
    ema = make("fm_unet").ema
    # 1 - (1 + k) ** -0.75, hand-computed: k=1 -> 1 - 2**-0.75 = 0.40540, k=9 -> 1 - 10**-0.75 = 0.82217
    assert [round(ema.decay(n), 5) for n in (0, 1, 2, 10)] == [0.0, 0.0, 0.40540, 0.82217]
    assert ema.decay(10**9) == 0.9999  # clamped at max_decay


@pytest.mark.parametrize("kind", list(SMALL))
def test_lerobot_train_step_advances_the_ema(kind) -> None:
    policy = make(kind)
    name, param = next((n, p) for n, p in policy.named_parameters() if p.ndim == 2)
    expected = param.detach().clone()
    lerobot_steps(policy, 1)  # decay 0: the average becomes the weights
    assert int(policy.ema.n_updates) == 1
    expected = param.detach().clone()
    torch.testing.assert_close(getattr(policy.ema, name.replace(".", "__")), expected)
    for n_before in (1, 2, 3):
        lerobot_steps(policy, 1)
        d = policy.ema.decay(n_before)
        expected = d * expected + (1 - d) * param.detach()
    shadow = getattr(policy.ema, name.replace(".", "__"))
    torch.testing.assert_close(shadow, expected)
    assert not torch.allclose(shadow, param)  # the average lags the weights
    assert all(p is not s for p in policy.get_optim_params() for s in policy.ema.shadows())


@pytest.mark.parametrize("kind", list(SMALL))
def test_inference_uses_the_ema_weights_and_they_are_saved(tmp_path, kind) -> None:
    policy = make(kind)
    lerobot_steps(policy, 4)
    policy.eval()
    b, noise = batch(9), torch.randn(B, H, A)
    raw_before = [p.detach().clone() for p in policy.parameters()]
    with_ema = policy.predict_action_chunk(b, noise=noise)
    assert all(
        torch.equal(a, p) for a, p in zip(raw_before, policy.parameters(), strict=True)
    )  # swapped back
    # The same network with the averaged weights copied in, and EMA off, gives the same chunk.
    twin = make(kind, use_ema=False).eval()
    twin.load_state_dict({k: v for k, v in policy.state_dict().items() if not k.startswith("ema.")})
    with torch.no_grad():
        for n, p in twin.named_parameters():
            p.copy_(getattr(policy.ema, n.replace(".", "__")))
    torch.testing.assert_close(twin.predict_action_chunk(b, noise=noise), with_ema)
    policy.train()
    raw = policy.predict_action_chunk(b, noise=noise)  # training mode: the raw weights
    assert not torch.allclose(raw, with_ema)
    policy.eval()
    policy.save_pretrained(tmp_path)
    with safe_open(str(tmp_path / "model.safetensors"), framework="pt") as f:
        assert any(k.startswith("ema.") for k in f.keys())  # noqa: SIM118
    loaded = SMALL[kind][1].from_pretrained(tmp_path).eval()
    torch.testing.assert_close(loaded.predict_action_chunk(b, noise=noise), with_ema)
    assert int(loaded.ema.n_updates) == 4
