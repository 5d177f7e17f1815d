"""DroQ networks, losses and update; the implicit-next-obs replay buffer."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from torch import nn

from pianoverse.rl.droq import Actor, Critic, DroQ, DroQConfig, critic_target, mlp, temperature_loss
from pianoverse.rl.replay import ReplayBuffer

OBS, ACT, B = 7, 3, 16
torch.set_num_threads(1)  # a busy 2-core box: more threads spin against each other (10x slower here)


def _cfg(**kw) -> DroQConfig:
    return DroQConfig(hidden_dims=(32, 32, 32), **kw)


def _batch(b: int = B, seed: int = 0) -> dict[str, torch.Tensor]:
    g = torch.Generator().manual_seed(seed)
    return {
        "obs": torch.randn(b, OBS, generator=g),
        "action": torch.rand(b, ACT, generator=g) * 2 - 1,
        "reward": torch.randn(b, generator=g),
        "next_obs": torch.randn(b, OBS, generator=g),
        "terminated": (torch.rand(b, generator=g) < 0.3).float(),
    }


def test_critic_layer_order_is_linear_dropout_layernorm_activation():
    net = mlp(5, (8, 8), 1, "gelu", dropout=0.01, layer_norm=True)
    kinds = [type(m) for m in net]
    assert kinds == [nn.Linear, nn.Dropout, nn.LayerNorm, nn.GELU] * 2 + [nn.Linear]
    assert net[1].p == 0.01
    actor_trunk = Actor(OBS, ACT, _cfg()).trunk
    assert not any(isinstance(m, (nn.Dropout, nn.LayerNorm)) for m in actor_trunk)


def test_shapes_and_action_bounds():
    cfg = _cfg(num_qs=2)
    actor, critic = Actor(OBS, ACT, cfg), Critic(OBS, ACT, cfg)
    obs = torch.randn(B, OBS)
    a, logp = actor.sample(obs)
    assert a.shape == (B, ACT) and logp.shape == (B,)
    assert a.abs().max() <= 1.0 and torch.isfinite(logp).all()
    assert actor.mode(obs).shape == (B, ACT)
    assert critic(obs, a).shape == (2, B)


def test_log_std_is_clamped():
    cfg = _cfg()
    actor = Actor(OBS, ACT, cfg)
    with torch.no_grad():
        actor.log_std.bias.fill_(100.0)
    d = actor.dist(torch.zeros(1, OBS))
    std = d.base_dist.base_dist.scale
    assert torch.allclose(std, torch.full_like(std, math.exp(cfg.log_std_max)))


def test_critic_target_matches_hand_computation():
    r = torch.tensor([1.0, -0.5, 2.0])
    done = torch.tensor([0.0, 1.0, 0.0])
    next_q = torch.tensor([[3.0, 1.0, -1.0], [2.0, 4.0, 0.5]])  # (num_qs, batch)
    logp = torch.tensor([-1.0, 0.2, 0.3])
    alpha, gamma = 0.5, 0.88
    y = critic_target(r, done, next_q, logp, alpha, gamma, backup_entropy=True)
    # r + gamma (1 - done) (min Q' - alpha logpi), by hand:
    expected = [1.0 + 0.88 * (2.0 - 0.5 * -1.0), -0.5, 2.0 + 0.88 * (-1.0 - 0.5 * 0.3)]
    assert torch.allclose(y, torch.tensor(expected))
    y_no_ent = critic_target(r, done, next_q, logp, alpha, gamma, backup_entropy=False)
    assert torch.allclose(y_no_ent, torch.tensor([1.0 + 0.88 * 2.0, -0.5, 2.0 + 0.88 * -1.0]))


def test_temperature_loss_value_and_direction():
    log_alpha = torch.tensor(math.log(2.0), requires_grad=True)
    logp = torch.tensor([1.0, 3.0])  # entropy = -2
    target = -1.5
    loss = temperature_loss(log_alpha, logp, target)
    assert loss.item() == pytest.approx(2.0 * (-2.0 - target))
    loss.backward()
    # Entropy below target -> loss gradient negative in log alpha -> gradient descent raises alpha.
    assert log_alpha.grad.item() < 0


def test_update_changes_weights_and_moves_target_by_tau():
    torch.manual_seed(0)
    agent = DroQ(OBS, ACT, _cfg(tau=0.1))
    assert agent.target_entropy == -0.5 * ACT
    assert agent.alpha.item() == pytest.approx(1.0)
    before = {k: v.clone() for k, v in agent.critic.state_dict().items()}
    target_before = {k: v.clone() for k, v in agent.target_critic.state_dict().items()}
    actor_before = [p.clone() for p in agent.actor.parameters()]
    info = agent.update(_batch())
    assert all(math.isfinite(v) for v in info.values())
    after = agent.critic.state_dict()
    key = "qs.0.0.weight"
    assert not torch.equal(before[key], after[key])
    expected_target = target_before[key] + 0.1 * (after[key] - target_before[key])
    assert torch.allclose(agent.target_critic.state_dict()[key], expected_target, atol=1e-6)
    assert any(not torch.equal(a, b) for a, b in zip(actor_before, agent.actor.parameters(), strict=True))
    assert agent.alpha.item() != pytest.approx(1.0)
    assert all(p.requires_grad for p in agent.critic.parameters())
    assert not any(p.requires_grad for p in agent.target_critic.parameters())


def test_update_is_deterministic_for_a_seed():
    def run() -> dict[str, torch.Tensor]:
        torch.manual_seed(3)
        agent = DroQ(OBS, ACT, _cfg())
        for i in range(3):
            agent.update(_batch(seed=i))
        return agent.actor.state_dict()

    a, b = run(), run()
    assert all(torch.equal(a[k], b[k]) for k in a)


def test_averaged_policy_follows_the_actor_at_its_rate_and_resumes():
    """``policy_average_rate``: the deterministic policy is a polyak average of the actor (exploration stays
    online), moved by the rate at every update, and kept in the training state; off, nothing changes."""
    torch.manual_seed(0)
    off = DroQ(OBS, ACT, _cfg())
    assert off.actor_average is None and off.policy_actor is off.actor
    assert "actor_average" not in off.training_state()  # checkpoints of runs without it are as before

    torch.manual_seed(0)
    agent = DroQ(OBS, ACT, _cfg(policy_average_rate=0.25))
    with torch.no_grad():
        agent.actor.mean.weight.zero_()  # weights set by hand (the residual's zero start) ...
    agent.sync_average()  # ... are where the average starts
    average_before = [p.clone() for p in agent.actor_average.parameters()]
    agent.update(_batch())
    pairs = zip(agent.actor_average.parameters(), agent.actor.parameters(), average_before, strict=True)
    for a, online, before in pairs:
        assert torch.allclose(a, before + 0.25 * (online - before), atol=1e-7)
    obs = torch.randn(4, OBS)
    assert torch.equal(agent.act(obs, deterministic=True), agent.actor_average.mode(obs))
    assert not torch.equal(agent.act(obs, deterministic=True), agent.actor.mode(obs))

    torch.manual_seed(1)
    resumed = DroQ(OBS, ACT, _cfg(policy_average_rate=0.25))
    resumed.load_training_state(agent.training_state())
    assert torch.equal(resumed.act(obs, deterministic=True), agent.act(obs, deterministic=True))


def test_bad_config_is_rejected():
    with pytest.raises(ValueError, match="activation"):
        DroQConfig(activation="swishy")
    with pytest.raises(ValueError, match="update_interval"):
        DroQConfig(update_interval=0)
    with pytest.raises(ValueError, match="policy_average_rate"):
        DroQConfig(policy_average_rate=1.5)


# --- replay ---------------------------------------------------------------------------------------------------


def _fill(buf: ReplayBuffer, episodes: list[int]) -> list[tuple[np.ndarray, np.ndarray]]:
    """Add episodes of the given lengths; obs value = a global counter; returns the true (obs, next_obs)."""
    pairs, c = [], 0.0
    for n in episodes:
        obs = np.full(buf.obs_dim, c, np.float32)
        for t in range(n):
            c += 1
            nxt = np.full(buf.obs_dim, c, np.float32)
            buf.add(
                obs, np.full(buf.act_dim, c, np.float32), c, nxt, terminated=False, episode_end=t == n - 1
            )
            pairs.append((obs[0], nxt[0]))
            obs = nxt
        c += 100  # next episode starts far away, so a wrong next_obs would show
    return pairs


def test_replay_implicit_next_obs_across_episodes_and_wraparound():
    buf = ReplayBuffer(capacity=11, obs_dim=2, act_dim=1)
    pairs = _fill(buf, [4, 3, 5, 2])  # 4+1 + 3+1 + 5+1 + 2+1 = 18 slots > 11: wraps
    batch = buf.sample(200, np.random.default_rng(0))
    true_next = {round(float(o), 3): float(n) for o, n in pairs}
    for o, n, r in zip(batch["obs"][:, 0], batch["next_obs"][:, 0], batch["reward"], strict=True):
        assert true_next[round(float(o), 3)] == pytest.approx(float(n))
        assert float(r) == pytest.approx(float(n))  # reward was the counter of the next obs
    assert len(buf) <= 11 - 2  # at least the episode-final and the open slot are not transitions


def test_replay_state_dict_round_trip_and_float16():
    buf = ReplayBuffer(capacity=50, obs_dim=3, act_dim=2, obs_dtype="float16")
    assert buf.obs.dtype == np.float16
    _fill(buf, [5, 6])
    copy = ReplayBuffer(capacity=50, obs_dim=3, act_dim=2, obs_dtype="float16")
    copy.load_state_dict(buf.state_dict())
    a = buf.sample(32, np.random.default_rng(1))
    b = copy.sample(32, np.random.default_rng(1))
    assert all(torch.equal(a[k], b[k]) for k in a)
    assert a["obs"].dtype == torch.float32
    with pytest.raises(ValueError, match="capacity"):
        ReplayBuffer(capacity=40, obs_dim=3, act_dim=2).load_state_dict(buf.state_dict())


def test_readme_names_the_source_of_each_droq_default() -> None:
    """Item 14 of issue 12: every DroQ default the README's table lists is the code's, with its source named."""
    from pathlib import Path

    readme = (Path(__file__).resolve().parents[2] / "README.md").read_text()
    table = readme.split("## DroQ specialists: where each default comes from", 1)[1].split("\n## ", 1)[0]
    rows = {r.split("|")[1].strip(): r for r in table.splitlines() if r.startswith("| ") and "---" not in r}
    c = DroQConfig()
    assert f"| {c.tau} |" in rows["τ (target update)"] and "EMA 0.05" in rows["τ (target update)"]
    assert c.update_interval == 2 and c.updates_per_interval == 1
    assert "update interval 2" in rows["update-to-data ratio"] and "UTD 0.5" in rows["update-to-data ratio"]
    assert f"| {c.discount} |" in rows["discount"] and "RP1M Table 4" in rows["discount"]
    assert (c.batch_size, c.replay_size, c.warmup_steps) == (256, 1_000_000, 5_000)
    assert c.hidden_dims == (256, 256, 256) and c.activation == "gelu" and c.critic_dropout == 0.01
    for row in rows.values():
        if row.split("|")[1].strip() != "setting":
            assert any(src in row for src in ("RP1M", "RoboPianist", "robopianist-rl")), row
