"""pianoverse.train.dagger: relabelled windows are padded exactly as the training windows LeRobot gives."""

from __future__ import annotations

import numpy as np
import torch

from pianoverse.data.loader import WindowedFrames
from pianoverse.env import layout
from pianoverse.testing import policy_dataset
from pianoverse.train.dagger import episode_windows, training_windows


def test_episode_windows_match_the_dataset_windows(tmp_path):
    n_obs, horizon, frames = 2, 4, 12
    ds = policy_dataset(tmp_path / "ds", episodes=2, frames=frames)
    keys = [layout.AGENT_POS.lerobot_key, layout.ENVIRONMENT_STATE.lerobot_key, "action"]
    columns = ds.hf_dataset.with_format("numpy")
    first = np.asarray(columns["episode_index"]) == 0
    episode = tuple(np.stack(columns[k])[first].astype(np.float32) for k in keys)
    ours = episode_windows(episode, n_obs, horizon)

    deltas = {keys[0]: [-1, 0], keys[1]: [-1, 0], "action": list(range(horizon))}
    lerobot = WindowedFrames(
        tmp_path / "ds", delta_indices=deltas, keys=keys, cache_dir=tmp_path / "c", return_task=False
    )
    want = lerobot.get_batch(list(range(frames)))
    for key in [*keys, "action_is_pad"]:
        torch.testing.assert_close(ours[key], torch.as_tensor(want[key]).to(ours[key].dtype), msg=key)
    assert ours["action_is_pad"][-1].tolist() == [False, True, True, True]
    every = training_windows(
        tmp_path / "ds", horizon, n_obs, tmp_path / "c"
    )  # the windows the rounds train on
    assert len(every["action"]) == 2 * frames
    torch.testing.assert_close(every["action"][:frames], ours["action"])


def test_rounds_relabel_fine_tune_save_and_are_reused(tmp_path):
    """Two rounds on a real song: the student's own states are labelled (6 frames per episode per round, summed
    over rounds), the weights move, each round is a loadable checkpoint, and a rerun reuses the last one."""
    from safetensors.torch import load_file

    from pianoverse.eval.policy import PolicySpec, load_policy
    from pianoverse.testing import untrained_fmt
    from pianoverse.train.dagger import run_rounds

    ds = tmp_path / "ds"
    policy_dataset(ds, episodes=2, frames=12)
    start = untrained_fmt(tmp_path / "start", dim=32, n_layers=1, n_heads=4, num_inference_steps=2)
    seen: list[tuple[int, int]] = []
    kw = dict(steps=3, episodes=1, batch_size=8, max_steps=6)
    last = run_rounds(
        start, ds, ["robopianist/CMajorScaleTwoHands"], tmp_path / "out", 2,
        on_round=lambda r, stats, ckpt: seen.append((r, stats["relabelled_frames"])), **kw,
    )  # fmt: skip
    assert last == tmp_path / "out" / "round1" and seen == [(0, 6), (1, 12)]
    before, after = load_file(start / "model.safetensors"), load_file(last / "model.safetensors")
    assert any(not torch.equal(before[k], after[k]) for k in before)
    load_policy(PolicySpec(str(last)))  # a checkpoint pianoverse eval can run
    stamp = (last / "model.safetensors").stat().st_mtime_ns
    assert run_rounds(start, ds, ["robopianist/CMajorScaleTwoHands"], tmp_path / "out", 2, **kw) == last
    assert (last / "model.safetensors").stat().st_mtime_ns == stamp  # reused, not retrained
    other = {**kw, "steps": 2}
    assert run_rounds(start, ds, ["robopianist/CMajorScaleTwoHands"], tmp_path / "out", 2, **other) == last
    assert (last / "model.safetensors").stat().st_mtime_ns != stamp  # other settings: the rounds are redone
    control = run_rounds(
        start, ds, ["robopianist/CMajorScaleTwoHands"], tmp_path / "ctl", 1, **{**kw, "episodes": 0}
    )
    assert (control / "model.safetensors").is_file()


def test_a_reused_env_and_labeller_relabel_as_fresh_ones(tmp_path):
    """run_rounds builds one env and IK labeller per song and reuses them across episodes and rounds: an episode
    played after another equals the same episode in a fresh env."""
    from pianoverse.eval.policy import load_lerobot
    from pianoverse.testing import untrained_fmt
    from pianoverse.train.dagger import labelled_env, relabelled_episode

    adapter = load_lerobot(
        untrained_fmt(tmp_path / "p", dim=32, n_layers=1, n_heads=4, num_inference_steps=2)
    )
    song = "robopianist/CMajorScaleTwoHands"
    env, labeller = labelled_env(song, 8)
    first = relabelled_episode(adapter, env, labeller, 1000)
    relabelled_episode(adapter, env, labeller, 1001)
    again = relabelled_episode(adapter, env, labeller, 1000)
    fresh = relabelled_episode(adapter, *labelled_env(song, 8), 1000)
    assert len(first[0]) == 8
    for a, b, c in zip(first, again, fresh, strict=True):
        np.testing.assert_array_equal(a, b)
        np.testing.assert_array_equal(a, c)


def test_the_labeller_is_the_datasets_own_ik_expert(tmp_path):
    """DAgger labels with the IK options of the card the dataset was built from; a dataset without a build record
    (or built from other experts) gets the defaults."""
    import json

    from pianoverse.data import features as F
    from pianoverse.train.dagger import labeller_options

    record = tmp_path / "ds" / F.BUILD_FILE
    record.parent.mkdir(parents=True)
    record.write_text(json.dumps({"spec": {"specialists": {"ik": {"press_lead": 2}, "dir": None}}}))
    assert labeller_options(tmp_path / "ds") == {"press_lead": 2}
    record.write_text(json.dumps({"spec": {"specialists": {"ik": None, "dir": "specialists"}}}))
    assert labeller_options(tmp_path / "ds") == {}
    assert labeller_options(tmp_path / "elsewhere") == {}


def test_rollout_workers_relabel_the_same_episodes(tmp_path):
    """Two rollout processes play the round's episodes from the saved weights: the rounds end with the very
    weights of the serial loop (the same episodes, seeds, order and fine-tuning batches)."""
    from safetensors.torch import load_file

    from pianoverse.testing import untrained_fmt
    from pianoverse.train.dagger import run_rounds

    ds = tmp_path / "ds"
    policy_dataset(ds, episodes=2, frames=12)
    start = untrained_fmt(tmp_path / "start", dim=32, n_layers=1, n_heads=4, num_inference_steps=2)
    kw = dict(steps=3, episodes=2, batch_size=8, max_steps=6)
    song = ["robopianist/CMajorScaleTwoHands"]
    serial = load_file(run_rounds(start, ds, song, tmp_path / "serial", 2, **kw) / "model.safetensors")
    pooled = load_file(
        run_rounds(start, ds, song, tmp_path / "pool", 2, workers=2, **kw) / "model.safetensors"
    )
    assert serial.keys() == pooled.keys()
    for k in serial:
        torch.testing.assert_close(pooled[k], serial[k], rtol=0, atol=0, msg=k)
