"""FMT few-step option (issue 14 §2): the shortcut-model objective, its step-size input, its cached path, and
that the default (``few_step="none"``) is the plain FMT bit for bit."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from fixtures.policies import fmt_batch as batch
from fixtures.policies import small_fmt as policy

from pianoverse.env import layout
from pianoverse.policies.common import obs_window
from pianoverse.policies.flow_solvers import solver_times
from pianoverse.policies.fmt import FMTConfig, FMTPolicy
from pianoverse.policies.fmt.inference import CachedVelocity
from pianoverse.policies.shortcut import inference_step_size, sample_shortcut_steps
from pianoverse.testing import policy_episode

H, A = 4, layout.ACTION_DIM

pytestmark = pytest.mark.usefixtures("one_thread")


def synthetic_windows(n_frames: int = 40, seed: int = 0) -> dict[str, torch.Tensor]:
    """Every (2-frame observation, 4-step action chunk) window of one ``pianoverse.testing`` episode."""
    frames = policy_episode(np.random.default_rng(seed), n_frames)
    col = {k: torch.from_numpy(np.stack([f[k] for f in frames])) for k in frames[0]}
    starts = range(1, n_frames - H + 1)
    out = {
        k: torch.stack([col[k][s - 1 : s + 1] for s in starts])
        for k in (layout.AGENT_POS.lerobot_key, layout.ENVIRONMENT_STATE.lerobot_key)
    }
    out["action"] = torch.stack([col["action"][s : s + H] for s in starts])
    out["action_is_pad"] = torch.zeros(len(starts), H, dtype=torch.bool)
    return out


def test_default_is_the_plain_fmt_bit_for_bit():
    """Loss (train mode, fixed seed) and chunk (eval, fixed noise) of the default config, recorded with the code
    before the few-step option existed (main at 5e70c67); the weights have the same keys and sizes."""
    p, b = policy(), batch()
    assert p.config.few_step == "none" and p.model.velocity.step_size_emb is None
    sd = p.state_dict()
    assert len(sd) == 127 and sum(v.numel() for v in sd.values()) == 124559
    assert not any("velocity.step_size_emb" in k for k in sd)
    torch.manual_seed(123)
    loss = p.train().forward(b)[0].detach()
    assert float(loss) == pytest.approx(1.5181103944778442, rel=1e-6)
    noise = torch.randn(3, H, A, generator=torch.Generator().manual_seed(7))
    chunk = p.eval().predict_action_chunk(b, noise=noise)
    want = [-1.0, 0.6060479879379272, 1.0, -0.8647359013557434, -0.0047075822949409485, 1.0]
    torch.testing.assert_close(chunk[0, 0, :6], torch.tensor(want), rtol=1e-5, atol=1e-6)
    assert float(chunk.sum()) == pytest.approx(-9.386558532714844, abs=1e-4)


def test_step_grid_sampling():
    t, big, half_q = sample_shortcut_steps(4096, 128)
    levels = torch.log2(1 / big)
    assert set(levels.round().long().tolist()) == set(range(7))  # 2d = 1 ... 1/64
    assert torch.all(t + big <= 1.0 + 1e-6)  # the big step ends inside the path
    assert torch.allclose(t / big, (t / big).round())  # t on the grid of its step
    assert torch.all(half_q[big == 2 / 128] == 0)  # the finest half step is the flow (d = 0)
    torch.testing.assert_close(half_q[big > 2 / 128], big[big > 2 / 128] / 2)
    # N-step sampling asks for d = 1/N; from N = max_steps on, the finest step, i.e. the flow (d = 0)
    assert [inference_step_size(n, 16) for n in (1, 2, 8, 10, 16, 32)] == [1.0, 0.5, 0.125, 0.1, 0.0, 0.0]
    with pytest.raises(ValueError, match="power of two"):
        sample_shortcut_steps(4, 100)
    with pytest.raises(ValueError, match="few_step"):
        FMTConfig(device="cpu", few_step="consistency")


def test_step_size_changes_the_velocity():
    p, b = policy(few_step="shortcut"), batch()
    assert p.model.velocity.step_size_emb is not None
    with torch.no_grad():
        cond = p.model.encode(*obs_window(b, 2))
        x, t = torch.randn(3, H, A), torch.full((3,), 0.25)
        v0 = p.model(x, t, cond, torch.zeros(3))
        torch.testing.assert_close(p.model(x, t, cond), v0)  # no d = the flow velocity (d = 0)
        v_half = p.model(x, t, cond, torch.full((3,), 0.5))
    assert (v_half - v0).abs().max() > 1e-3
    noise = torch.randn(3, H, A, generator=torch.Generator().manual_seed(1))
    one, two = (p.predict_action_chunk(b, noise=noise, num_inference_steps=n) for n in (1, 2))
    assert not torch.allclose(one, two)


def test_cached_equals_uncached_with_shortcut():
    """Eval mode (cached K/V and time+step tokens) against train mode (training graph; dropout 0)."""
    p, b = policy(few_step="shortcut", dropout=0.0, clip_sample=False), batch()
    noise = torch.randn(3, H, A, generator=torch.Generator().manual_seed(4))
    for solver, steps in (("euler", 1), ("euler", 2), ("euler", 10), ("heun", 2)):
        cached = p.eval().predict_action_chunk(b, noise=noise, num_inference_steps=steps, ode_solver=solver)
        uncached = p.train().predict_action_chunk(
            b, noise=noise, num_inference_steps=steps, ode_solver=solver
        )
        torch.testing.assert_close(cached, uncached, rtol=1e-5, atol=1e-5)
    # the cached net at one prepared (time, step) equals the module called with that d
    p.eval()
    with torch.no_grad():
        cond = p.model.encode(*obs_window(b, 2))
        net = CachedVelocity(p.model.velocity)
        net.prepare(cond, solver_times("euler", 4), step_size=0.25)
        want = p.model(noise, torch.full((3,), 0.5), cond, torch.full((3,), 0.25))
        torch.testing.assert_close(net(noise, 0.5), want, rtol=1e-5, atol=1e-5)


def test_shortcut_loss_is_finite_and_decreases():
    torch.manual_seed(0)
    p = policy(few_step="shortcut", use_ema=False).train()
    data = synthetic_windows()
    opt = torch.optim.Adam(p.parameters(), lr=1e-3)
    losses, sc = [], []
    for _ in range(30):
        loss, info = p.forward(data)
        assert torch.isfinite(loss) and "sc_loss" in info and np.isfinite(info["sc_loss"])
        opt.zero_grad()
        loss.backward()
        opt.step()
        losses.append(loss.item())
        sc.append(info["sc_loss"])
    assert np.mean(losses[-5:]) < 0.85 * np.mean(losses[:5]), losses
    # the per-sample loss covers the whole batch; a quarter of it is the self-consistency part
    per_sample, _ = p.forward(data, reduction="none")
    assert per_sample.shape == (data["action"].shape[0],) and torch.isfinite(per_sample).all()


def test_shortcut_checkpoint_round_trip(tmp_path):
    p = policy(few_step="shortcut")
    p.save_pretrained(tmp_path)
    loaded = FMTPolicy.from_pretrained(tmp_path)
    assert loaded.config.few_step == "shortcut" and loaded.model.velocity.step_size_emb is not None
    b, noise = batch(), torch.randn(3, H, A)
    torch.testing.assert_close(
        p.predict_action_chunk(b, noise=noise, num_inference_steps=2),
        loaded.predict_action_chunk(b, noise=noise, num_inference_steps=2),
    )
