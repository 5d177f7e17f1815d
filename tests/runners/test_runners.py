"""run_tasks (local processes and Ray) and train-many's retry / skip / manifest behaviour."""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest

from pianoverse.runners import TaskError, run_tasks

# Only light imports at module level: spawned workers import this module to find the task functions.


# Module-level so spawned workers can unpickle them (they import this test module by name).
def square_or_fail(item: dict) -> int:
    """Fails for 'bad' always, and for 'flaky' on its first try (counted in a file)."""
    if item["name"] == "bad":
        raise ValueError("bad item on purpose")
    if item["name"] == "flaky":
        marker = Path(item["dir"]) / "flaky_tries"
        tries = int(marker.read_text()) if marker.exists() else 0
        marker.write_text(str(tries + 1))
        if tries == 0:
            raise RuntimeError("flaky first try")
    return item["x"] ** 2


def thread_env(_: int) -> str:
    """What torch reads at import to size its thread pool (importing torch here would cost seconds)."""
    return f"{os.environ.get('OMP_NUM_THREADS')}/{os.environ.get('MKL_NUM_THREADS')}"


def fake_train_song(task: dict) -> dict:
    """Stands in for train_song_task: 'broken' always fails; others write metrics.json (= done)."""
    out = Path(task["out"])
    out.mkdir(parents=True, exist_ok=True)
    calls = out / "calls"
    calls.write_text(str(int(calls.read_text()) + 1 if calls.exists() else 1))
    if task["song"] == "broken":
        raise FileNotFoundError(f"no such song {task['song']!r}")
    metrics = {"song": task["song"], "f1": 0.5, "step": task["config"]["steps"]}
    (out / "metrics.json").write_text(json.dumps(metrics))
    return metrics


def _items(tmp_path: Path) -> list[dict]:
    return [
        {"name": n, "x": x, "dir": str(tmp_path)} for n, x in (("a", 2), ("bad", 3), ("flaky", 4), ("b", 5))
    ]


def test_local_retries_and_records_errors_without_stopping_others(tmp_path):
    finals = []
    res = run_tasks(
        square_or_fail, _items(tmp_path), workers=2, backend="local", retries=1, on_result=finals.append
    )
    assert [r.ok for r in res] == [True, False, True, True]
    assert [r.value for r in res if r.ok] == [4, 16, 25]
    bad = res[1]
    assert bad.attempts == 2 and "ValueError: bad item on purpose" in bad.error
    assert res[2].attempts == 2 and (tmp_path / "flaky_tries").read_text() == "2"
    assert res[0].attempts == 1
    assert sorted(r.index for r in finals) == [0, 1, 2, 3]  # each item reported once, when final


def test_local_workers_use_one_thread():
    res = run_tasks(thread_env, [0], workers=1)
    assert res[0].ok and res[0].value == "1/1"


def test_bad_runner_arguments():
    with pytest.raises(TaskError, match="backend"):
        run_tasks(abs, [1], backend="slurm")
    with pytest.raises(TaskError, match="workers"):
        run_tasks(abs, [1], workers=0)
    assert run_tasks(abs, []) == []


def test_train_many_manifest_retry_and_skip(tmp_path):
    from pianoverse.rl.specialist import SpecialistConfig, train_many

    cfg = SpecialistConfig(steps=7)
    songs = ["robopianist/A", "broken", "seg-b"]
    m = train_many(songs, cfg, tmp_path, workers=2, retries=2, fn=fake_train_song, progress=False)
    on_disk = json.loads((tmp_path / "manifest.json").read_text())
    assert on_disk == m
    s = m["songs"]
    assert s["robopianist/A"]["status"] == "done" and s["robopianist/A"]["dir"] == "robopianist__A"
    assert s["seg-b"]["metrics"]["f1"] == 0.5 and s["seg-b"]["metrics"]["step"] == 7
    assert s["broken"]["status"] == "failed" and s["broken"]["attempts"] == 3
    assert "FileNotFoundError" in s["broken"]["error"]
    assert (tmp_path / "broken" / "calls").read_text() == "3"

    # Rerun: finished songs are skipped (not called again), the failed one is tried again.
    m = train_many(songs, cfg, tmp_path, workers=2, retries=0, fn=fake_train_song, progress=False)
    assert (tmp_path / "robopianist__A" / "calls").read_text() == "1"
    assert (tmp_path / "seg-b" / "calls").read_text() == "1"
    assert (tmp_path / "broken" / "calls").read_text() == "4"
    assert m["songs"]["broken"]["attempts"] == 4 and m["songs"]["seg-b"]["status"] == "done"


def test_ray_backend_runs_and_retries(tmp_path):
    import ray

    import pianoverse

    # Ray workers import the task function's module by name: let them find this test module, and the same
    # pianoverse as this process (a checkout's src/ may come before an installed copy).
    tests_dir = str(Path(__file__).resolve().parent)
    src_dir = str(Path(pianoverse.__file__).resolve().parents[1])
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False, configure_logging=False,
             runtime_env={"env_vars": {"PYTHONPATH": os.pathsep.join([tests_dir, src_dir])}})  # fmt: skip
    try:
        res = run_tasks(square_or_fail, _items(tmp_path), workers=2, backend="ray", retries=1)
    finally:
        ray.shutdown()
    assert [r.ok for r in res] == [True, False, True, True]
    assert [r.value for r in res if r.ok] == [4, 16, 25]
    assert res[1].attempts == 2 and "bad item on purpose" in res[1].error
