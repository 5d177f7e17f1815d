"""The report: markdown/HTML written, plots are real non-empty PNGs, piano roll drawn from a saved rollout."""

from __future__ import annotations

import numpy as np

from pianoverse.eval.aggregate import PIANO_METRICS, EpisodeResult, build_eval_info, write_json_atomic
from pianoverse.eval.report import plot_pianoroll, summary_table, write_report
from pianoverse.eval.rollout import EpisodeTrace

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def _trace(seed: int) -> EpisodeTrace:
    rng = np.random.default_rng(seed)
    target = np.zeros((60, 88), dtype=bool)
    target[5:20, 40] = target[25:40, 44] = target[30:55, 47] = True
    played = target & (rng.random(target.shape) < 0.7)
    played[10:15, 60] = True  # a wrong key
    sustain = np.zeros(60, dtype=bool)
    return EpisodeTrace(played, target, sustain, sustain, rewards=np.ones(60), success=False)


def _info(tmp_path, replay_song_a: bool = False):
    """Three songs played once; ``replay_song_a``: song-a a second time, with other key presses."""
    from pianoverse import metrics

    results = []
    plays = [("in", "song-a", 0), ("in", "song-b", 0), ("ood", "song-c", 0)]
    plays += [("in", "song-a", 1)] if replay_song_a else []
    for i, (group, task, ep) in enumerate(plays):
        trace = _trace(i)
        rel = f"rollouts/{task}_ep{ep}.npz"
        trace.save(tmp_path / rel)
        m = metrics.episode_metrics(trace.target_keys, trace.played_keys, trace.target_sustain,
                                    trace.played_sustain, dt=0.05)  # fmt: skip
        results.append(EpisodeResult(group, task, ep, ep, 60, 60.0, 1.0, False, m, rollout_path=rel))
    info = build_eval_info(results, eval_s=3.0, meta={"policy": "test", "songs": "in,ood"})
    write_json_atomic(info, tmp_path / "eval_info.json")
    return info


def _is_png(path) -> bool:
    data = path.read_bytes()
    return data[:8] == PNG_MAGIC and len(data) > 5_000


def test_write_report_files(tmp_path):
    info = _info(tmp_path)
    files = write_report(info, tmp_path)
    for name in ("f1_per_song", "f1_by_split", "pianoroll_song-a", "pianoroll_song-c"):
        assert _is_png(files[name]), name
    md = (tmp_path / "report.md").read_text()
    assert "| in | 2 | 2 |" in md and "| ood | 1 | 1 |" in md
    assert "![f1_per_song](plots/f1_per_song.png)" in md
    html = (tmp_path / "report.html").read_text()
    assert html.count("data:image/png;base64,") == len([f for f in files.values() if f.suffix == ".png"])


def test_summary_table_uses_song_means(tmp_path):
    info = _info(tmp_path, replay_song_a=True)
    rows = summary_table(info)
    assert rows[0][:4] == ["split", "songs", "episodes", "F1 mean"]
    by_split = {r[0]: r for r in rows[1:]}
    f1_in = np.mean([t["metrics"]["f1_mean"] for t in info["per_task"] if t["task_group"] == "in"])
    assert by_split["in"][3] == f"{f1_in:.3f}"
    assert set(by_split) == {"in", "ood", "all"}
    sd = rows[0].index("F1 SD (episodes)")
    song_a = info["per_task"][0]["metrics"]["f1"]
    assert len(song_a) == 2 and song_a[0] != song_a[1]
    assert by_split["in"][sd] == f"{np.std(song_a, ddof=1):.3f}"  # the only song played twice
    assert by_split["ood"][sd] == "–"  # one episode: no spread to report
    assert set(info["overall"]["piano"]) == set(PIANO_METRICS)


def test_pianoroll_colours_hits_misses_and_wrong_keys(tmp_path):
    trace = _trace(0)
    npz = trace.save(tmp_path / "r.npz")
    out = plot_pianoroll(npz, tmp_path / "roll.png", "test")
    assert _is_png(out)
    import matplotlib.image as mpimg

    img = mpimg.imread(out)[..., :3]
    red = (img[..., 0] > 0.7) & (img[..., 1] < 0.3) & (img[..., 2] < 0.3)
    green = (img[..., 1] > 0.5) & (img[..., 0] < 0.3)
    grey = (np.abs(img[..., 0] - 0.6) < 0.05) & (np.abs(img[..., 1] - 0.6) < 0.05)
    assert red.sum() > 50 and green.sum() > 50 and grey.sum() > 50
