"""The dataset check CI runs: a small IK card is built and ``verify`` (format + content) must find nothing; the
content checks themselves are shown to catch copies, near-duplicates, NaNs and a normaliser without its floor.

The card relabels with two student rollouts per round from a reset that ignores the seed (no randomised start):
only the seeded action noise on the student's actions tells them apart, so a build that drops it makes copies.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest
import yaml

from pianoverse.data import features as F
from pianoverse.data.build import build
from pianoverse.data.quality import (
    NEAR_DUPLICATE_ATOL,
    ContentChecks,
    normaliser_problems,
    policy_normaliser_problems,
)
from pianoverse.data.verify import verify

REPO = Path(__file__).resolve().parents[2]
SONG = "robopianist/CMajorChordProgressionTwoHands"
STEPS = 30
SPEC = {
    "name": "content-check",
    "version": "0.1.0",
    "repo_id": "local/content-check",
    "env": {"max_episode_steps": STEPS},
    "songs": {"ids": [SONG]},
    "specialists": {"ik": {}},
    "rollouts": {"per_song": 2, "action_noise": 0.05},  # seed 0, as relabel.seed: their streams must not meet
    "relabel": {
        "enabled": True,
        "student": {"hidden_dims": [32], "train_steps": 20, "batch_size": 32, "lr": 0.001},
        "rounds": 2,
        "episodes_per_round": 2,
        "stop_return_fraction": None,
    },
}


def write_card(path: Path, spec: dict) -> Path:
    path.mkdir(parents=True)
    shutil.copy(REPO / "dataset_cards" / "rp1m-plus-plus-tiny" / "README.md", path / "README.md")
    (path / "build.yaml").write_text(yaml.safe_dump(spec))
    return path


@pytest.fixture(scope="module")
def built(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("content")
    return build(write_card(root / "card", SPEC), root / "out", progress=False).out


def _episodes(root: Path) -> dict[int, dict[str, np.ndarray]]:
    from pianoverse.data.columns import column_array

    table = pq.read_table(next((root / "data").rglob("*.parquet")))
    ep = column_array(table, "episode_index")
    cols = {k: column_array(table, k) for k in (F.STATE, F.EXECUTED_ACTION, F.ACTION)}
    return {int(e): {k: v[ep == e] for k, v in cols.items()} for e in np.unique(ep)}


def test_the_built_card_passes_every_check(built: Path) -> None:
    assert verify(built) == []


def test_the_student_rollouts_of_a_round_differ(built: Path) -> None:
    side = pq.read_table(built / F.EPISODES_TABLE).to_pylist()
    eps = _episodes(built)
    for r in (0, 1):
        a, b = [s["episode_index"] for s in side if s["relabel_round"] == r]
        assert not np.array_equal(eps[a][F.EXECUTED_ACTION], eps[b][F.EXECUTED_ACTION])
        assert np.abs(eps[a][F.STATE] - eps[b][F.STATE]).max() > NEAR_DUPLICATE_ATOL
    relabel = [s for s in side if s["label_source"] == "relabel"]
    assert all(s["action_noise"] == 0.05 for s in relabel)
    assert len({s["rollout_seed"] for s in side}) == len(side)  # no student rollout reuses an expert's seed


def test_the_build_reports_its_frames_per_cpu_second(built: Path) -> None:
    import json

    cost = json.loads((built / "build_report.json").read_text())["cost"]
    assert cost["songs_frames"] == 6 * STEPS and cost["songs_cpu_s"] > 0
    assert 0 < cost["frames_per_cpu_s"] < cost["songs_frames_per_cpu_s"]
    assert "frames per CPU-second" in (built / "build_report.md").read_text()


def test_a_build_that_wrote_nothing_new_reports_no_rate() -> None:
    """A work dir seeded with every episode (the RP1M twin) rolls out nothing: its rate is null in strict JSON."""
    import json

    from pianoverse.data.report import _cost_lines, build_cost

    cost = build_cost([{"cost": {"cpu_s": 2.0, "frames": 0}}], frames=100, merge_cpu_s=1.0)
    assert cost["songs_frames_per_cpu_s"] is None and cost["frames_per_cpu_s"] is None
    assert cost["merge_frames_per_cpu_s"] == 100.0
    json.dumps(cost, allow_nan=False)
    assert (
        "no frame rolled out" in _cost_lines(cost)[0]
        and "merge 1 s (100 frames/CPU-s)" in _cost_lines(cost)[0]
    )
    unmeasured = build_cost([{"cost": {"cpu_s": 2.0, "frames": 50}}], frames=100, merge_cpu_s=float("nan"))
    json.dumps(unmeasured, allow_nan=False)
    assert unmeasured["songs_frames_per_cpu_s"] == 25.0 and unmeasured["frames_per_cpu_s"] is None


def _table(states: list[np.ndarray]):
    """A data table of episodes with the given observation.state (other columns: fixed, finite)."""
    import pyarrow as pa

    n = sum(len(s) for s in states)
    ep = np.concatenate([np.full(len(s), e) for e, s in enumerate(states)])
    frame = np.concatenate([np.arange(len(s)) for s in states])
    cols = {
        F.STATE: np.concatenate(states).astype(np.float32),
        F.ENV_STATE: np.zeros((n, 3), np.float32),
        F.ACTION: np.zeros((n, 2), np.float32),
        "task_index": np.zeros(n, np.int64),
        "frame_index": frame,
        "episode_index": ep,
    }
    arrays = {
        k: pa.FixedSizeListArray.from_arrays(pa.array(v.reshape(-1)), v.shape[1])
        if v.ndim == 2
        else pa.array(v)
        for k, v in cols.items()
    }
    return pa.table(arrays)


def _found(states: list[np.ndarray]) -> list[str]:
    checks = ContentChecks([F.STATE])
    checks.add(_table(states))
    return checks.problems()


def test_copies_near_duplicates_and_nans_are_found() -> None:
    rng = np.random.default_rng(0)
    a, b = rng.normal(size=(40, 4)), rng.normal(size=(40, 4))
    assert _found([a, b]) == []
    assert "are copies" in " ".join(_found([a, a.copy()]))
    near = _found([a, a + NEAR_DUPLICATE_ATOL / 4])
    assert len(near) == 1 and "near-duplicates" in near[0]
    assert _found([a, b[:30]]) == []  # other lengths are other episodes
    nan = a.copy()
    nan[3, 1] = np.nan
    assert "1 non-finite values" in " ".join(_found([nan, b]))


def test_a_normaliser_without_its_floor_is_found(built: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """The zero-std action dim (sustain) and constant goal dims pass through the floors; LeRobot's bare eps fails."""
    import json

    import pianoverse.policies.common as common

    stats = json.loads((built / "meta" / "stats.json").read_text())
    assert min(stats[F.ACTION]["std"]) == 0.0  # the IK never uses the pedal
    assert normaliser_problems(built) == []
    stats[F.STATE]["std"][0] = 0.0
    stats[F.STATE]["min"][0] = stats[F.STATE]["max"][0] = stats[F.STATE]["mean"][0]
    assert policy_normaliser_problems(stats) == []
    monkeypatch.setattr(common, "floor_stats", lambda s, *a, **k: s)
    for ptype in ("fmt", "fm_unet", "ddim_unet"):
        monkeypatch.setattr(
            f"pianoverse.policies.{ptype}.processor_{ptype}.floor_stats", lambda s, *a, **k: s
        )
    found = policy_normaliser_problems(stats)
    assert {p.split("'s")[0].split(": ")[1] for p in found} == {"fmt", "fm_unet", "ddim_unet"}
    assert all(F.STATE in p for p in found)


def test_a_rarely_lit_goal_dimension_passes_verify(built: Path, tmp_path: Path) -> None:
    """A goal dim lit in one frame of a large RP1M++ dataset has a std just above 1e-3 (the 300-song build's case):
    no normaliser that reads ``meta/stats.json`` divides by it (the policies leave the environment state as it is;
    the relabel student scales by its own song's frames), so verify passes it."""
    import json

    copy = tmp_path / "ds"
    shutil.copytree(built, copy)
    stats_path = copy / "meta" / "stats.json"
    stats = json.loads(stats_path.read_text())
    p = 1 / 530_000
    stats[F.ENV_STATE]["mean"][0], stats[F.ENV_STATE]["std"][0] = p, (p * (1 - p)) ** 0.5
    stats[F.ENV_STATE]["min"][0], stats[F.ENV_STATE]["max"][0] = 0.0, 1.0
    stats_path.write_text(json.dumps(stats))
    side = pq.read_table(copy / F.EPISODES_TABLE)
    assert "relabel" in set(side.column("label_source").to_pylist())
    assert normaliser_problems(copy) == []
