"""A plan specialist on disk: ``pianoverse specialist plan`` resumes a killed run where it stopped (and ends where an
uninterrupted run ends), a saved plan loads as a policy, bad input is one line."""

from __future__ import annotations

import json

import numpy as np
import pytest
from typer.testing import CliRunner

from pianoverse.cli import app
from pianoverse.control.plan.config import PlanConfig
from pianoverse.control.plan.store import compute, load
from pianoverse.errors import InputError
from pianoverse.eval.policy import PolicySpec, detect_kind, load_policy

SONG = "seg-2958ea084375"
SHORT = {"max_episode_steps": 40}


class Killed(Exception):
    pass


def test_a_killed_run_resumes_from_its_last_finished_iteration(tmp_path) -> None:
    whole = compute(SONG, tmp_path / "whole", PlanConfig(iterations=2), SHORT)

    def kill_after_first(it) -> None:
        if it.index == 1:
            raise Killed

    with pytest.raises(Killed):
        compute(SONG, tmp_path / "killed", PlanConfig(iterations=2), SHORT, progress=kill_after_first)
    metrics = json.loads((tmp_path / "killed" / "metrics.json").read_text())
    assert metrics["status"] == "running" and len(metrics["iterations"]) == 2
    seen = []
    resumed = compute(SONG, tmp_path / "killed", PlanConfig(iterations=2), SHORT, progress=seen.append)
    assert [it.index for it in seen] == [2]  # only the iteration that had not finished
    assert [h.f1 for h in resumed.history] == [h.f1 for h in whole.history]
    assert np.array_equal(resumed.plan.corrections.dy, whole.plan.corrections.dy)
    metrics = json.loads((tmp_path / "killed" / "metrics.json").read_text())
    assert metrics["status"] == "finished" and metrics["f1_per_iteration"] == [h.f1 for h in whole.history]


def test_a_saved_plan_loads_as_a_policy_and_replays_its_best_iteration(tmp_path) -> None:
    from pianoverse.eval.rollout import episode_metrics, make_env, run_episode

    saved = compute(SONG, tmp_path / "p", PlanConfig(iterations=1), SHORT)
    assert detect_kind(tmp_path / "p") == "plan"
    loaded = load(tmp_path / "p")
    assert loaded.best == saved.best and np.array_equal(loaded.plan.corrections.dz, saved.plan.corrections.dz)
    policy = load_policy(PolicySpec(str(tmp_path / "p")))
    env = make_env(SONG, SHORT)
    policy.bind_env(env.unwrapped)
    f1 = episode_metrics(run_episode(env, policy, seed=0))["f1"]
    env.close()
    assert f1 == pytest.approx(saved.history[saved.best].f1)


def test_bad_input_is_one_line(tmp_path) -> None:
    runner = CliRunner()
    res = runner.invoke(app, ["specialist", "plan", "--song", SONG, "--out", str(tmp_path / "x"),
                              "--plan-options", '{"nope": 1}'])  # fmt: skip
    assert res.exit_code == 2 and res.output.count("error:") == 1 and "nope" in res.output
    (tmp_path / "other").mkdir()
    (tmp_path / "other" / "file.txt").write_text("not a plan")
    res = runner.invoke(app, ["specialist", "plan", "--song", SONG, "--out", str(tmp_path / "other")])
    assert res.exit_code == 2 and "not a plan specialist" in res.output
    with pytest.raises(InputError):
        load(tmp_path / "other")


def test_the_plan_cache_plans_a_song_once_and_keys_on_what_changes_the_plan(tmp_path, monkeypatch) -> None:
    from pianoverse.control.plan import store

    monkeypatch.setenv(store.CACHE_ENV, str(tmp_path / "cache"))
    planned = []
    real = store.compute
    monkeypatch.setattr(store, "compute", lambda *a, **k: planned.append(a[1]) or real(*a, **k))
    config = PlanConfig(iterations=0)
    first = store.compute_cached(SONG, config, SHORT)
    again = store.compute_cached(SONG, config, SHORT)
    path = store.cache_path(SONG, config, SHORT)
    assert planned == [path, path] and store.is_plan_dir(path)
    assert np.array_equal(again.plan.command, first.plan.command)
    assert (
        again.cpu_s == store.load(path).cpu_s
    )  # loaded as saved, not planned again (its CPU time would differ)
    assert store.cache_path(SONG, config, {**SHORT, "hand_offset": 0.01}) != path
    assert store.cache_path(SONG, PlanConfig(iterations=1), SHORT) != path
    assert store.cache_path("seg-027d184bd438", config, SHORT) != path
    midi = tmp_path / "song.mid"
    midi.write_bytes(b"MThd one")
    one = store.cache_path(str(midi), config, SHORT)
    midi.write_bytes(b"MThd two")
    assert store.cache_path(str(midi), config, SHORT) != one and one.name.startswith("song-")
    monkeypatch.setenv(store.CACHE_ENV, "0")
    assert store.cache_path(SONG, config, SHORT) is None
    store.compute_cached(SONG, config, SHORT)
    assert planned[-1] is None  # no cache: planned in memory


def test_builds_share_finished_plans_through_the_cache(tmp_path, monkeypatch) -> None:
    """A build's plan (its work dir's own copy) is published to the cache once finished, and the next build of the
    song (a nested card, the RP1M twin) copies it in instead of planning it again."""
    from pianoverse.atomic import leftovers
    from pianoverse.control.plan import planner, store

    monkeypatch.setenv(store.CACHE_ENV, str(tmp_path / "cache"))
    planned = []
    real_plan, real_compute = planner.plan_song, store.compute
    monkeypatch.setattr(planner, "plan_song", lambda *a, **k: planned.append(a[1]) or real_plan(*a, **k))
    config = PlanConfig(iterations=1)
    cached = store.cache_path(SONG, config, SHORT)

    def kill_after_first(it) -> None:
        if it.index == 0:
            raise Killed

    monkeypatch.setattr(store, "compute", lambda *a, **k: real_compute(*a, progress=kill_after_first))
    with pytest.raises(Killed):
        store.compute_shared(SONG, tmp_path / "a" / "plan", config, SHORT)
    assert not cached.exists()  # a killed build publishes nothing
    monkeypatch.setattr(store, "compute", real_compute)
    first = store.compute_shared(SONG, tmp_path / "a" / "plan", config, SHORT)  # resumed in its work dir
    spent = store.load(tmp_path / "a" / "plan").cpu_s
    assert planned == [SONG] and first.finished and store.load(cached).cpu_s == spent
    again = store.compute_shared(SONG, tmp_path / "b" / "plan", config, SHORT)
    assert planned == [SONG]  # copied in, not planned
    assert again.cpu_s == spent and np.array_equal(again.plan.command, first.plan.command)
    assert store.is_plan_dir(tmp_path / "b" / "plan") and not leftovers(tmp_path / "b" / "plan")
    assert store.compute_cached(SONG, config, SHORT).cpu_s == spent  # the cache's own callers see it too
    store.compute_shared(SONG, tmp_path / "c" / "plan", PlanConfig(iterations=0), SHORT)
    assert planned == [SONG, SONG]  # other options: planned anew
    monkeypatch.setenv(store.CACHE_ENV, "0")
    store.compute_shared(SONG, tmp_path / "d" / "plan", config, SHORT)
    assert planned == [SONG, SONG, SONG]  # no cache: each build plans its own
