"""FMT policy: tokens and shapes, the flow-matching loss, the Euler sampler, queues, strict safetensors loading."""

from __future__ import annotations

import json

import pytest
import torch
from fixtures.policies import FEATURES
from fixtures.policies import fmt_batch as batch
from fixtures.policies import small_fmt as small_policy
from lerobot.configs.types import FeatureType, PolicyFeature
from safetensors.torch import load_file, save_file

from pianoverse.env import layout
from pianoverse.policies.checkpoint import PolicyLoadError
from pianoverse.policies.common import ObservationTokenizer, euler_integrate, split_tokens, token_specs
from pianoverse.policies.fmt import FMTConfig, FMTPolicy
from pianoverse.policies.fmt.modeling_fmt import VelocityTransformer

B, T, H, A = 3, 2, 4, layout.ACTION_DIM


pytestmark = pytest.mark.usefixtures("one_thread")


def test_token_split_follows_layout():
    specs = token_specs()
    assert [n for n, _ in specs][: layout.GOAL_ROWS] == [f"goal_t{r}" for r in range(layout.GOAL_ROWS)]
    # every observation value is in exactly one token
    assert sum(w for _, w in specs) == layout.OBSERVATION_DIM
    state = torch.arange(layout.AGENT_POS.size, dtype=torch.float32)
    env = torch.arange(layout.ENVIRONMENT_STATE.size, dtype=torch.float32) + 1000
    parts = split_tokens(state, env)
    goal = layout.ENVIRONMENT_STATE["goal"]
    row3 = env[goal.start + 3 * layout.GOAL_ROW_SIZE : goal.start + 4 * layout.GOAL_ROW_SIZE]
    assert torch.equal(parts[3], row3)  # goal row 3 = 88 keys + sustain of look-ahead step 3
    assert torch.equal(parts[layout.GOAL_ROWS], state[layout.AGENT_POS["fingertip_positions"].slice])
    assert parts[-1][-1] == env[layout.ENVIRONMENT_STATE["sustain_state"].start]
    assert [p.shape[-1] for p in parts] == [w for _, w in specs]


def test_tokenizer_and_chunk_shapes():
    tok = ObservationTokenizer(dim=16, n_obs_steps=T)
    b = batch()
    out = tok(b[layout.AGENT_POS.lerobot_key], b[layout.ENVIRONMENT_STATE.lerobot_key])
    # 11 goal rows + fingertips + hands + piano, per frame
    assert out.shape == (B, T * (layout.GOAL_ROWS + 3), 16)
    policy = small_policy()
    assert policy.predict_action_chunk(b).shape == (B, H, A)
    assert policy.predict_action_chunk(b, num_inference_steps=1).shape == (B, H, A)
    with pytest.raises(ValueError, match="n_obs_steps"):
        policy.predict_action_chunk({k: v[:, :1] if k.startswith("observation") else v for k, v in b.items()})


def test_loss_matches_hand_computation_and_leaves_padding_out():
    policy = small_policy()
    b = batch()
    g = torch.Generator().manual_seed(1)
    noise, t = torch.randn(B, H, A, generator=g), torch.tensor([0.1, 0.5, 0.9])
    loss, info = policy.forward(b, noise=noise, time=t)
    per_sample, _ = policy.forward(b, reduction="none", noise=noise, time=t)
    # by hand: a_t = (1 - t) a0 + t a1, target a1 - a0, squared error averaged over the real steps only
    a1, st = (
        b["action"],
        policy.model.encode(b[layout.AGENT_POS.lerobot_key], b[layout.ENVIRONMENT_STATE.lerobot_key]),
    )
    a_t = (1 - t)[:, None, None] * noise + t[:, None, None] * a1
    sq = (policy.model(a_t, t, st) - (a1 - noise)) ** 2
    n_real = [4, 2, 1]
    expect = torch.stack([sq[i, : n_real[i]].mean() for i in range(B)])
    torch.testing.assert_close(per_sample, expect)
    pooled = sum(sq[i, : n_real[i]].sum() for i in range(B)) / (sum(n_real) * A)
    torch.testing.assert_close(loss, pooled)
    assert per_sample.shape == (B,) and info["fm_loss"] == pytest.approx(loss.item())


def test_euler_sampler_recovers_two_modes():
    """A small flow model (the FMT core) trained briefly on a 2-D bimodal target samples both modes."""
    torch.manual_seed(0)
    net = VelocityTransformer(
        action_dim=2, horizon=1, dim=32, n_layers=2, n_heads=2, ff_mult=2, dropout=0.0, time_scale=1000.0
    )
    cond = torch.zeros(1, 1, 32)
    modes = torch.tensor([[0.8, 0.8], [-0.8, -0.8]])
    opt = torch.optim.Adam(net.parameters(), lr=3e-3)
    for _ in range(200):
        a1 = modes[torch.randint(0, 2, (256,))] + 0.05 * torch.randn(256, 2)
        a0, t = torch.randn(256, 2), torch.rand(256)
        a_t = (1 - t)[:, None] * a0 + t[:, None] * a1
        loss = ((net(a_t[:, None], t, cond.expand(256, -1, -1))[:, 0] - (a1 - a0)) ** 2).mean()
        opt.zero_grad()
        loss.backward()
        opt.step()
    with torch.no_grad():
        x = euler_integrate(lambda x, t: net(x, t, cond.expand(512, -1, -1)), torch.randn(512, 1, 2), 10)[
            :, 0
        ]
    dist = torch.cdist(x, modes)  # (512, 2)
    near = dist.min(dim=1).values < 0.3
    share = (dist.argmin(dim=1)[near] == 0).float().mean()
    assert near.float().mean() > 0.8, near.float().mean()
    assert 0.25 < share < 0.75, share  # both modes, neither collapsed


def test_select_action_queues_and_reset():
    policy = small_policy(n_action_steps=2)
    b = batch()
    frame = {k: v[:, -1] for k, v in b.items() if k.startswith("observation")}
    noise = torch.randn(B, H, A)
    chunk = policy.predict_action_chunk({k: torch.stack([v, v], 1) for k, v in frame.items()}, noise=noise)
    a0 = policy.select_action(frame, noise=noise)
    a1 = policy.select_action(frame, noise=torch.randn(B, H, A))  # popped from the queue, not re-sampled
    torch.testing.assert_close(a0, chunk[:, 0])
    torch.testing.assert_close(a1, chunk[:, 1])
    assert len(policy.queues.actions) == 0
    policy.reset()
    assert len(policy.queues.obs[layout.AGENT_POS.lerobot_key]) == 0


def test_save_load_same_outputs(tmp_path):
    policy = small_policy()
    policy.save_pretrained(tmp_path)
    loaded = FMTPolicy.from_pretrained(tmp_path)
    b, noise = batch(), torch.randn(B, H, A)
    torch.testing.assert_close(
        policy.predict_action_chunk(b, noise=noise), loaded.predict_action_chunk(b, noise=noise)
    )


def test_rejects_pickles_and_mismatched_weights(tmp_path):
    policy = small_policy()
    good = tmp_path / "good"
    policy.save_pretrained(good)
    pickled = tmp_path / "pickled"
    pickled.mkdir()
    (pickled / "config.json").write_text((good / "config.json").read_text())
    torch.save(policy.state_dict(), pickled / "pytorch_model.bin")
    with pytest.raises(PolicyLoadError, match="pytorch_model.bin.*safetensors only"):
        FMTPolicy.from_pretrained(pickled)
    # wrong shapes: the config says 64 wide, the weights are 32 wide
    cfg = json.loads((good / "config.json").read_text())
    (good / "config.json").write_text(json.dumps({**cfg, "dim": 64}))
    with pytest.raises(PolicyLoadError, match=r"(?s)model\.safetensors.*wrong shapes"):
        FMTPolicy.from_pretrained(good)
    # missing keys: one decoder layer fewer in the file than the config asks for
    (good / "config.json").write_text(json.dumps(cfg))
    weights = load_file(good / "model.safetensors")
    save_file({k: v for k, v in weights.items() if "layers.1." not in k}, good / "model.safetensors")
    with pytest.raises(PolicyLoadError, match="missing keys"):
        FMTPolicy.from_pretrained(good)
    # a pickle renamed to model.safetensors
    torch.save(policy.state_dict(), good / "model.safetensors")
    with pytest.raises(PolicyLoadError, match="not a readable safetensors"):
        FMTPolicy.from_pretrained(good)


def test_config_checks():
    with pytest.raises(ValueError, match="observation.environment_state"):
        FMTConfig(
            device="cpu",
            input_features={"observation.state": PolicyFeature(FeatureType.STATE, (76,))},
            output_features=FEATURES["output_features"],
        ).validate_features()
    with pytest.raises(ValueError, match="divisible"):
        FMTConfig(device="cpu", dim=30, n_heads=4)
    cfg = FMTConfig(device="cpu", dtype="bfloat16")
    assert cfg.dtype == "float32"  # bf16 autocast is CUDA-only
    assert cfg.observation_delta_indices == [-1, 0] and cfg.action_delta_indices == [0, 1, 2, 3]
    assert cfg.drop_n_last_frames == 0
