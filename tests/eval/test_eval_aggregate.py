"""eval_info.json shape (LeRobot's keys) and the aggregation maths on known inputs."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from pianoverse.eval.aggregate import (
    PIANO_METRICS,
    EpisodeResult,
    build_eval_info,
    load_eval_info,
    spread,
    write_json_atomic,
)

LEROBOT_TASK_KEYS = {"sum_rewards", "max_rewards", "successes", "video_paths", "predicted_video_paths"}
LEROBOT_GROUP_KEYS = {"avg_sum_reward", "avg_max_reward", "pc_success", "n_episodes", "video_paths"}
LEROBOT_OVERALL_KEYS = LEROBOT_GROUP_KEYS | {"eval_s", "eval_ep_s"}


def _ep(
    group: str, task: str, ep: int, f1: float, reward: float = 1.0, success: bool = False
) -> EpisodeResult:
    metrics = dict.fromkeys(PIANO_METRICS, 0.5)
    metrics["f1"] = f1
    metrics["onset_median_abs_error_ms"] = float("nan") if f1 == 0 else 10.0 * ep
    return EpisodeResult(group, task, ep, seed=ep, n_steps=10, sum_reward=reward * 10, max_reward=reward,
                         success=success, metrics=metrics)  # fmt: skip


def test_spread_known_values():
    s = spread([0.1, 0.2, 0.3, 0.4, float("nan")])
    assert s["n"] == 4
    assert s["mean"] == pytest.approx(0.25)
    assert s["median"] == pytest.approx(0.25)
    assert s["std"] == pytest.approx(np.std([0.1, 0.2, 0.3, 0.4]))
    # numpy linear percentiles of [.1 .2 .3 .4]: q25 = 0.175, q75 = 0.325
    assert s["q25"] == pytest.approx(0.175)
    assert s["q75"] == pytest.approx(0.325)
    assert s["iqr"] == pytest.approx(0.15)
    assert (s["min"], s["max"]) == (0.1, 0.4)
    assert math.isnan(spread([])["mean"]) and spread([float("nan")])["n"] == 0


def test_build_eval_info_shape_and_split_aggregation():
    results = [
        # split "in": song a has two episodes (F1 0.8, 0.6 -> song mean 0.7), song b one (0.9)
        _ep("in", "a", 0, 0.8, reward=1.0, success=True),
        _ep("in", "a", 1, 0.6, reward=3.0),
        _ep("in", "b", 0, 0.9, reward=2.0, success=True),
        # split "ood": three songs 0.1, 0.2, 0.6
        _ep("ood", "c", 0, 0.1),
        _ep("ood", "d", 0, 0.2),
        _ep("ood", "e", 0, 0.6),
    ]
    info = build_eval_info(results, eval_s=12.0, meta={"policy": "zero"})

    assert [t["task_id"] for t in info["per_task"]] == ["a", "b", "c", "d", "e"]
    a = info["per_task"][0]
    assert a["task_group"] == "in"
    assert LEROBOT_TASK_KEYS <= set(a["metrics"])
    assert a["metrics"]["sum_rewards"] == [10.0, 30.0]
    assert a["metrics"]["f1"] == [0.8, 0.6]
    assert a["metrics"]["f1_mean"] == pytest.approx(0.7)
    # how much one episode says: the SD over a song's episodes, NaN for a song played once
    assert a["metrics"]["f1_episode_std"] == pytest.approx(np.std([0.8, 0.6], ddof=1))
    assert math.isnan(info["per_task"][1]["metrics"]["f1_episode_std"])

    g_in, g_ood = info["per_group"]["in"], info["per_group"]["ood"]
    assert LEROBOT_GROUP_KEYS <= set(g_in)
    assert g_in["n_episodes"] == 3 and g_in["n_songs"] == 2
    assert g_in["avg_sum_reward"] == pytest.approx((10 + 30 + 20) / 3)
    assert g_in["avg_max_reward"] == pytest.approx(2.0)
    assert g_in["pc_success"] == pytest.approx(200 / 3)
    # songs count once: mean of song means (0.7, 0.9), not of the three episodes
    assert g_in["piano"]["f1"]["mean"] == pytest.approx(0.8)
    assert g_ood["piano"]["f1"]["mean"] == pytest.approx(0.3)
    assert g_ood["piano"]["f1"]["median"] == pytest.approx(0.2)
    assert g_ood["piano"]["f1"]["iqr"] == pytest.approx(0.4 - 0.15)
    assert g_ood["piano"]["f1"]["std"] == pytest.approx(np.std([0.1, 0.2, 0.6]))
    assert g_in["f1_episode_std"]["n"] == 1 and g_ood["f1_episode_std"]["n"] == 0
    assert g_in["f1_episode_std"]["median"] == pytest.approx(np.std([0.8, 0.6], ddof=1))

    o = info["overall"]
    assert LEROBOT_OVERALL_KEYS <= set(o)
    assert o["n_episodes"] == 6 and o["n_songs"] == 5
    assert o["eval_s"] == 12.0 and o["eval_ep_s"] == pytest.approx(2.0)
    assert o["piano"]["f1"]["mean"] == pytest.approx(np.mean([0.7, 0.9, 0.1, 0.2, 0.6]))
    assert set(o["piano"]) == set(PIANO_METRICS)
    assert info["pianoverse"] == {"policy": "zero"}


def test_json_has_no_nan_and_round_trips(tmp_path):
    info = build_eval_info([_ep("ood", "x", 0, 0.0)], eval_s=1.0)
    path = write_json_atomic(info, tmp_path / "eval_info.json")
    text = path.read_text()
    assert "NaN" not in text
    back = load_eval_info(path)
    assert back["per_task"][0]["metrics"]["onset_median_abs_error_ms"] == [None]
    assert back["overall"]["piano"]["onset_median_abs_error_ms"]["n"] == 0
    assert not list(tmp_path.glob(".*"))  # no temp file left beside it


def test_load_eval_info_errors_name_the_file(tmp_path):
    bad = tmp_path / "eval_info.json"
    bad.write_text("{not json")
    with pytest.raises(ValueError, match="eval_info.json: not valid JSON"):
        load_eval_info(bad)
    bad.write_text(json.dumps({"per_task": []}))
    with pytest.raises(ValueError, match="missing 'per_group'"):
        load_eval_info(bad)
    with pytest.raises(FileNotFoundError, match="nothere"):
        load_eval_info(tmp_path / "nothere" / "eval_info.json")
