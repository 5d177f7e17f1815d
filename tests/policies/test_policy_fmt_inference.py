"""FMT inference: the cached velocity equals the training graph, ODE solvers, inference weight dtypes, padding."""

from __future__ import annotations

from types import SimpleNamespace

import pytest
import torch
from fixtures.policies import FEATURES

from pianoverse.env import layout
from pianoverse.policies.common import euler_integrate, flow_matching_pair, masked_mse, obs_window
from pianoverse.policies.flow_solvers import integrate, solver_times
from pianoverse.policies.fmt import FMTConfig, FMTPolicy
from pianoverse.policies.fmt.inference import CachedVelocity

B, T, H, A = 3, 2, 4, layout.ACTION_DIM


pytestmark = pytest.mark.usefixtures("one_thread")


def batch(seed: int = 0) -> dict[str, torch.Tensor]:
    """Three samples with 0, 2 and 3 padded chunk steps (padded actions hold the last real one, as LeRobot pads)."""
    g = torch.Generator().manual_seed(seed)
    pad = torch.tensor([[False] * 4, [False, False, True, True], [False, True, True, True]])
    action = torch.rand(B, H, A, generator=g) * 2 - 1
    last = (~pad).sum(1) - 1
    action = torch.where(pad[..., None], action[torch.arange(B), last][:, None], action)
    return {
        layout.AGENT_POS.lerobot_key: torch.randn(B, T, layout.AGENT_POS.size, generator=g),
        layout.ENVIRONMENT_STATE.lerobot_key: (
            torch.rand(B, T, layout.ENVIRONMENT_STATE.size, generator=g) < 0.1
        ).float(),
        "action": action,
        "action_is_pad": pad,
    }


def policy(**kw) -> FMTPolicy:
    torch.manual_seed(0)
    cfg = FMTConfig(device="cpu", dim=32, n_layers=2, n_heads=4, **{**FEATURES, **kw})
    return FMTPolicy(cfg).eval()


def cond_of(p: FMTPolicy, b: dict) -> torch.Tensor:
    return p.model.encode(*obs_window(b, p.config.n_obs_steps))


@torch.no_grad()
def test_cached_velocity_equals_training_graph():
    p, b = policy(), batch()
    cond = cond_of(p, b)
    net = CachedVelocity(p.model.velocity)
    times = solver_times("heun", 4)
    net.prepare(cond, times)
    x = torch.randn(B, H, A, generator=torch.Generator().manual_seed(3))
    for t in times:
        want = p.model(x, torch.full((B,), t), cond)
        torch.testing.assert_close(net(x, t), want, rtol=1e-5, atol=1e-5)


def test_cached_chunk_equals_uncached_for_fixed_noise():
    """Eval mode (cached) against train mode (training graph per step; dropout 0 so it is deterministic)."""
    p, b = policy(dropout=0.0), batch()
    noise = torch.randn(B, H, A, generator=torch.Generator().manual_seed(4))
    for solver in ("euler", "midpoint", "heun"):
        cached = p.eval().predict_action_chunk(b, noise=noise, num_inference_steps=3, ode_solver=solver)
        uncached = p.train().predict_action_chunk(b, noise=noise, num_inference_steps=3, ode_solver=solver)
        torch.testing.assert_close(cached, uncached, rtol=1e-5, atol=1e-5)
    # the Euler sampler is the paper's: same as the shared euler_integrate on the training graph
    with torch.no_grad():
        cond = cond_of(p, b)
        ref = euler_integrate(lambda x, t: p.model(x, t, cond), noise, 3).clamp(-1, 1)
    torch.testing.assert_close(p.eval().predict_action_chunk(b, noise=noise, num_inference_steps=3), ref)


def test_training_prediction_is_the_inference_prediction_with_padding():
    """Issue 12.4: padded chunk steps were masked out of self-attention in training but not at inference.

    The per-sample loss from ``forward`` must equal the loss of the inference-time velocity at the same noised
    chunk, for samples with 0, 2 and 3 padded steps (the padding mask made them differ).
    """
    p, b = policy(), batch()
    assert b["action_is_pad"].any()
    noise = torch.randn(B, H, A, generator=torch.Generator().manual_seed(5))
    t = torch.tensor([0.2, 0.5, 0.8])
    per_sample, _ = p.forward(b, reduction="none", noise=noise, time=t)
    x_t, target = flow_matching_pair(b["action"], noise, t)
    net = CachedVelocity(p.model.velocity)
    with torch.no_grad():
        net.prepare(cond_of(p, b), t.tolist())
        pred = torch.stack([net(x_t[i : i + 1].expand(B, -1, -1), float(t[i]))[i] for i in range(B)])
    torch.testing.assert_close(per_sample, masked_mse(pred, target, b["action_is_pad"]), rtol=1e-5, atol=1e-6)


def test_solvers_order():
    """dx/dt = t: midpoint and Heun are exact in one step, Euler is not; on dx/dt = x Heun's error falls 4x per
    halving of the step (second order) and Euler's 2x."""
    x0 = torch.zeros(1, 1, 1)
    for solver in ("midpoint", "heun"):
        torch.testing.assert_close(integrate(lambda x, t: torch.full_like(x, t), x0, 1, solver), x0 + 0.5)
    torch.testing.assert_close(integrate(lambda x, t: torch.full_like(x, t), x0, 1, "euler"), x0)
    one = torch.ones(1, 1, 1, dtype=torch.float64)
    e = torch.e
    for solver, ratio in (("euler", 2.0), ("heun", 4.0), ("midpoint", 4.0)):
        err = [abs(float(integrate(lambda x, t: x, one, n, solver)) - e) for n in (8, 16)]
        assert err[0] / err[1] == pytest.approx(ratio, rel=0.15), (solver, err)
    assert solver_times("heun", 2) == [0.0, 0.5, 1.0] and solver_times("midpoint", 1) == [0.0, 0.5]
    with pytest.raises(ValueError, match="ode_solver"):
        integrate(lambda x, t: x, one, 2, "rk45")


@pytest.mark.parametrize(
    "dtype, max_rel, byte_ratio", [("bfloat16", 0.03, 0.5), ("float16", 0.005, 0.55), ("int8", 0.1, 0.4)]
)
def test_low_precision_weights_stay_close(dtype, max_rel, byte_ratio):
    p, b = policy(), batch()
    noise = torch.randn(B, H, A, generator=torch.Generator().manual_seed(6))
    with torch.no_grad():
        cond, x = cond_of(p, b), noise
        full, low = CachedVelocity(p.model.velocity), CachedVelocity(p.model.velocity, dtype)
        for net in (full, low):
            net.prepare(cond, [0.3])
        v32, vlow = full(x, 0.3), low(x, 0.3)
    assert vlow.dtype == torch.float32
    rel = float((vlow - v32).norm() / v32.norm())
    assert 0 < rel < max_rel, rel  # lower precision, but the same function
    layer_bytes = [sum(lin.n_bytes for layer in n.layers for lin in layer.linears()) for n in (full, low)]
    assert layer_bytes[1] <= byte_ratio * layer_bytes[0]
    # the config field picks it
    chunk = policy(inference_dtype=dtype).predict_action_chunk(b, noise=noise)
    assert chunk.shape == (B, H, A) and torch.isfinite(chunk).all()


def test_cache_follows_weight_updates():
    p, b = policy(dropout=0.0, clip_sample=False, use_ema=False), batch()
    noise = torch.randn(B, H, A)
    before = p.predict_action_chunk(b, noise=noise)
    assert p.inference_net() is p.inference_net()  # kept while the weights are unchanged
    with torch.no_grad():
        p.model.velocity.action_out.bias.add_(0.5)
    after = p.predict_action_chunk(b, noise=noise)
    assert not torch.allclose(before, after)
    torch.testing.assert_close(after, p.train().predict_action_chunk(b, noise=noise), rtol=1e-5, atol=1e-5)
    # an EMA-style .data swap to storage updated in place keeps pointers and versions: n_updates tells
    p.eval()
    p.ema = SimpleNamespace(n_updates=0)
    net = p.inference_net()
    bias = p.model.velocity.action_out.bias
    shadow = bias.detach().clone()
    bias.data, shadow.data = shadow.data, bias.data
    bias.data, shadow.data = shadow.data, bias.data  # swapped out again: same storage as before
    assert p.inference_net() is net
    p.ema.n_updates = 1
    assert p.inference_net() is not net


def test_cache_follows_the_shared_ema_option():
    """With EMA on (the default), eval predicts with the averaged weights, cached, and follows each update."""
    p, b = policy(dropout=0.0, clip_sample=False), batch()
    assert p.ema is not None
    noise = torch.randn(B, H, A)
    before = p.predict_action_chunk(b, noise=noise)
    with torch.no_grad():
        p.model.velocity.action_out.bias.add_(0.5)
    torch.testing.assert_close(p.predict_action_chunk(b, noise=noise), before)  # the average has not moved
    p.ema.update()
    p.ema.update()
    p.ema.update()  # the first updates copy the weights (decay 0), so the average now has the new bias
    after = p.predict_action_chunk(b, noise=noise)
    assert not torch.allclose(before, after)
    with p.ema.swapped_in():
        uncached = p.train().predict_action_chunk(b, noise=noise)
    torch.testing.assert_close(after, uncached, rtol=1e-5, atol=1e-5)


def test_config_rejects_unknown_dtype_and_solver():
    with pytest.raises(ValueError, match="inference_dtype"):
        FMTConfig(device="cpu", inference_dtype="fp8")
    with pytest.raises(ValueError, match="ode_solver"):
        FMTConfig(device="cpu", ode_solver="rk45")


@pytest.mark.parametrize("dtype", ["float32", "bfloat16"])
def test_traced_graph_equals_eager(dtype):
    """inference_graph='trace' (one TorchScript graph per chunk) gives the eager cached path's chunk."""
    b = batch()
    noise = torch.randn(B, H, A, generator=torch.Generator().manual_seed(8))
    for few_step in ("none", "shortcut"):
        eager = policy(inference_dtype=dtype, few_step=few_step, clip_sample=False)
        traced = policy(inference_dtype=dtype, few_step=few_step, clip_sample=False, inference_graph="trace")
        for solver, steps in (("euler", 1), ("euler", 10), ("heun", 2)):
            want = eager.predict_action_chunk(b, noise=noise, num_inference_steps=steps, ode_solver=solver)
            got = traced.predict_action_chunk(b, noise=noise, num_inference_steps=steps, ode_solver=solver)
            torch.testing.assert_close(got, want, rtol=1e-5, atol=1e-5)
        # traced once per batch shape x solver x steps, then reused; a new observation gives a new chunk
        assert len(traced._inference[1]._graphs) == 3  # the net predict used (EMA weights)
        other = traced.predict_action_chunk(batch(seed=1), noise=noise, num_inference_steps=10)
        assert not torch.allclose(other, got)
        torch.testing.assert_close(
            other, eager.predict_action_chunk(batch(seed=1), noise=noise, num_inference_steps=10)
        )
        assert len(traced._inference[1]._graphs) == 3  # the net predict used (EMA weights)


def test_compiled_graph_equals_eager():
    """inference_graph='compile' (the solve compiled by inductor with its C++ wrapper) gives the eager chunk, with
    the sample prediction's velocity too; compiled once per batch shape x solver x steps x threads, then reused."""
    b = batch()
    noise = torch.randn(B, H, A, generator=torch.Generator().manual_seed(8))
    eager = policy(clip_sample=False, prediction="sample")
    compiled = policy(clip_sample=False, prediction="sample", inference_graph="compile")
    want = eager.predict_action_chunk(b, noise=noise, num_inference_steps=2)
    torch.testing.assert_close(compiled.predict_action_chunk(b, noise=noise, num_inference_steps=2), want)
    other = compiled.predict_action_chunk(batch(seed=1), noise=noise, num_inference_steps=2)
    torch.testing.assert_close(
        other, eager.predict_action_chunk(batch(seed=1), noise=noise, num_inference_steps=2)
    )
    assert not torch.allclose(other, want)
    graphs = compiled._inference[1]._graphs
    assert len(graphs) == 1 and next(iter(graphs))[-1] == torch.get_num_threads()
    for p in (eager, compiled):  # new weights (the EMA copies them): a new net, compiled for them
        with torch.no_grad():
            p.model.velocity.action_out.bias.add_(0.3)
        for _ in range(3):
            p.ema.update()
    moved = compiled.predict_action_chunk(b, noise=noise, num_inference_steps=2)
    torch.testing.assert_close(moved, eager.predict_action_chunk(b, noise=noise, num_inference_steps=2))
    assert not torch.allclose(moved, want)


@pytest.mark.parametrize("graph", ["trace", "compile"])
@pytest.mark.parametrize("dtype", ["float16", "int8"])
def test_graphs_reject_packed_weights(graph, dtype):
    with pytest.raises(ValueError, match=f"inference_graph '{graph}' runs float32"):
        FMTConfig(device="cpu", inference_dtype=dtype, inference_graph=graph)
    with pytest.raises(ValueError, match="inference_graph must be one of"):
        FMTConfig(device="cpu", inference_graph="onnx")


def test_sample_prediction_trains_the_chunk_and_samples_through_its_velocity():
    """``prediction="sample"``: the loss is the MSE of the net's output to the clean chunk; every sampler path
    (cached eager, traced, training graph) turns that output into the same velocity, and one Euler step from
    noise returns the net's prediction at t = 0 itself."""
    p, b = policy(dropout=0.0, prediction="sample"), batch()
    noise = torch.randn(B, H, A, generator=torch.Generator().manual_seed(6))
    t = torch.tensor([0.2, 0.5, 0.8])
    per_sample, _ = p.forward(b, reduction="none", noise=noise, time=t)
    x_t, _ = flow_matching_pair(b["action"], noise, t)
    with torch.no_grad():
        cond = cond_of(p, b)
        out = p.model(x_t, t, cond)
        torch.testing.assert_close(per_sample, masked_mse(out, b["action"], b["action_is_pad"]))
        at_zero = p.model(noise, torch.zeros(B), cond)
    one = p.eval().predict_action_chunk(b, noise=noise, num_inference_steps=1)
    torch.testing.assert_close(one, at_zero.clamp(-1, 1), rtol=1e-5, atol=1e-5)
    # Heun's last evaluation is at t = 1, where the velocity divides by the 1 - t floor (SAMPLE_MIN_GAP): float
    # rounding of the two paths is amplified there, so it gets a looser tolerance than Euler
    for solver, tol in (("euler", 1e-5), ("heun", 2e-4)):
        cached = p.eval().predict_action_chunk(b, noise=noise, num_inference_steps=3, ode_solver=solver)
        uncached = p.train().predict_action_chunk(b, noise=noise, num_inference_steps=3, ode_solver=solver)
        torch.testing.assert_close(cached, uncached, rtol=tol, atol=tol)
        assert torch.isfinite(cached).all()
    traced = policy(dropout=0.0, prediction="sample", inference_graph="trace")
    traced.load_state_dict(p.state_dict())
    torch.testing.assert_close(
        traced.eval().predict_action_chunk(b, noise=noise, num_inference_steps=3),
        p.eval().predict_action_chunk(b, noise=noise, num_inference_steps=3),
        rtol=1e-5,
        atol=1e-5,
    )
    with pytest.raises(ValueError, match="prediction"):
        policy(prediction="x0")
    with pytest.raises(ValueError, match="shortcut"):
        policy(prediction="sample", few_step="shortcut")
