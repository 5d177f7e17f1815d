"""The plan expert in a dataset card (``specialists: {plan: ...}``) and as the DAgger labeller of its dataset."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml

from pianoverse.env import make

SONG = "seg-2958ea084375"
BASE = {
    "name": "t",
    "version": "1.0.0",
    "repo_id": "org/t",
    "songs": {"ids": [SONG]},
    "rollouts": {"per_song": 1},
    "env": {"max_episode_steps": 30},
}


def test_card_plan_expert(tmp_path: Path) -> None:
    from pianoverse.data.experts import get_expert
    from pianoverse.data.spec import Card, SpecError, load_spec

    path = tmp_path / "build.yaml"
    path.write_text(yaml.safe_dump({**BASE, "specialists": {"plan": {"iterations": 0}}}))
    spec = load_spec(path)
    expert = get_expert(Card(dir=tmp_path, spec=spec, readme="", front_matter={}), SONG, tmp_path)
    assert expert.specialist_id.startswith("plan:")
    assert (tmp_path / "specialists" / "plan").is_dir()  # computed under the build's work dir (resumable)
    from pianoverse.control.plan.store import load
    from pianoverse.data.episodes import song_dirname

    twin = get_expert(Card(dir=tmp_path, spec=spec, readme="", front_matter={}), SONG, tmp_path / "twin")
    mine, theirs = (w / "specialists" / "plan" / song_dirname(SONG) for w in (tmp_path, tmp_path / "twin"))
    assert load(theirs).cpu_s == load(mine).cpu_s  # another build of the song (the twin) reuses the plan
    assert twin.specialist_id == expert.specialist_id
    env = make(SONG, options=expert.env_kwargs)
    obs, _ = env.reset(seed=0)
    np.testing.assert_array_equal(expert.act(obs, np.random.default_rng(0)), expert.label(obs))
    env.close()
    other = load_spec(path)
    other.specialists.plan = {"iterations": 1}
    assert other.fingerprint() != spec.fingerprint()  # another plan is another build
    path.write_text(yaml.safe_dump({**BASE, "specialists": {"plan": {"nope": 1}}}))
    with pytest.raises(SpecError, match="specialists.plan"):
        load_spec(path)
    path.write_text(yaml.safe_dump({**BASE, "specialists": {"plan": {}, "ik": {}}}))
    with pytest.raises(SpecError, match="exactly one"):
        load_spec(path)


def test_a_plan_dataset_is_relabelled_by_the_plan_expert() -> None:
    from pianoverse.control.plan.tracker import PlanController
    from pianoverse.train.dagger import labelled_env

    env, labeller = labelled_env(SONG, 30, {}, plan={"iterations": 0})
    try:
        assert isinstance(labeller, PlanController)
        obs, _ = env.reset(seed=0)
        labeller.reset(0)
        action = labeller.act(obs)
        assert action.shape == (39,) and np.all(np.abs(action) <= 1.0) and labeller.step == 0
    finally:
        env.close()
