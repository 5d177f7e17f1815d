"""experiments/specialist_curves/specialist_curves.py, run as a script on run directories made here: its table reads
each step off the runs' curves, labels each run by its directory or its config, and reads saved grid results."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import pianoverse
from pianoverse.rl.residual import ResidualConfig
from pianoverse.rl.specialist import SpecialistConfig

REPO = Path(pianoverse.__file__).resolve().parents[2]
SCRIPT = REPO / "experiments" / "specialist_curves" / "specialist_curves.py"
GRID = {"prior_mean": 0.6, "specialist_mean": 0.75, "diff_mean": 0.15, "diff_se": 0.02, "above_prior": 10.0,
        "offsets": 11.0}  # fmt: skip
RESIDUAL = SpecialistConfig(residual=ResidualConfig())
LIFTED = replace(RESIDUAL, residual=ResidualConfig(scale=0.03, prior_options={"lift_wrong": True}))
EVAL5 = {"eval_episodes": 5, "eval_env": {"randomize_hand_positions": True}}
# run directories whose name is not <method>__<song>: labelled by their config
BY_CONFIG = {
    "cmajor_residual": (LIFTED, "residual DroQ (ik lift_wrong=True, 0.03)"),
    "warm": (
        replace(RESIDUAL, residual=ResidualConfig(warmup="prior")),
        "residual DroQ (ik, 0.1, warmup=prior)",
    ),
    "taxed": (
        replace(RESIDUAL, residual=ResidualConfig(penalty=0.5)),
        "residual DroQ (ik, 0.1, penalty=0.5)",
    ),
    "res_eval": (
        replace(RESIDUAL, **EVAL5),
        "residual DroQ (ik, 0.1; eval 5 ep randomize_hand_positions=True)",
    ),
    "plain_eval": (SpecialistConfig(**EVAL5), "plain DroQ (eval 5 ep randomize_hand_positions=True)"),
    "x__seg-other": (LIFTED, "residual DroQ (ik lift_wrong=True, 0.03)"),  # "__" but not its song
}


def _run(root: Path, name: str, cfg: SpecialistConfig, points: dict, grid: dict | str | None = None) -> None:
    """A run directory as the trainer leaves it (config.json, curve.json) and, with ``grid``, the offsets_11.json
    that experiments/residual_offsets saves beside its model."""
    d = root / name
    d.mkdir(parents=True)
    (d / "config.json").write_text(json.dumps(cfg.to_dict()))
    curve = [
        {"step": s, "f1": f1, "onset_f1": on, "wall_s": s / 25.0} for s, (f1, on) in sorted(points.items())
    ]
    (d / "curve.json").write_text(json.dumps(curve))
    if grid is not None:
        (d / "offsets_11.json").write_text(grid if isinstance(grid, str) else json.dumps(grid))


def _script(*args: str) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": str(REPO / "src")}
    return subprocess.run([sys.executable, str(SCRIPT), *args], capture_output=True, text=True, env=env,
                          timeout=300)  # fmt: skip


def _markdown(text: str) -> dict[str, dict[str, str]]:
    """song -> column -> cell of the script's Markdown table."""
    lines = [line for line in text.splitlines() if line.startswith("| ")]
    header = [c.strip() for c in lines[0].strip("|").split("|")]
    rows = [[c.strip() for c in line.strip("|").split("|")] for line in lines[2:]]
    return {r[0]: dict(zip(header, r, strict=True)) for r in rows}


def test_the_table_reads_steps_best_window_and_grid_and_labels_every_run(tmp_path: Path) -> None:
    root = tmp_path / "curves"
    _run(root, "plain__a", SpecialistConfig(song="a"), {0: (0.0, 0.0), 50_000: (0.2, 0.1)})
    _run(root, "plain__c", SpecialistConfig(song="c"), {0: (0.0, 0.0)})  # started, not yet evaluated
    points_a = {
        0: (0.5, 0.1),
        25_000: (0.4, 0.1),
        40_000: (0.8, 0.3),
        50_000: (0.7, 0.3),
        60_000: (0.95, 0.4),
    }
    _run(root, "residual__a", replace(RESIDUAL, song="a"), points_a, {**GRID, "step": "200000"})
    points_b = {0: (0.6, 0.2), 50_000: (0.9, 0.4), 200_000: (0.95, 0.5)}
    _run(
        root,
        "residual__b",
        replace(RESIDUAL, song="b"),
        points_b,
        {**GRID, "diff_mean": -0.05, "step": "54471"},
    )
    _run(root, "residual__c", replace(RESIDUAL, song="c"), {50_000: (0.6, 0.2)})  # no saved grid result
    for i, (name, (cfg, _)) in enumerate(BY_CONFIG.items()):
        _run(root, name, replace(cfg, song=f"robopianist/Song{i}"), {50_000: (0.5, 0.2)})
    small = replace(RESIDUAL, song="robopianist/CMajorScaleTwoHands", residual=ResidualConfig(scale=0.03))
    _run(
        root, "residual003__robopianist_CMajorScaleTwoHands", small, {50_000: (0.5, 0.2)}
    )  # <method>__<song>
    _run(root, "broken__d", SpecialistConfig(song="d"), {50_000: (0.5, 0.2)}, "{not json")
    labels = ["plain", "residual", "residual003", *(label for _, label in BY_CONFIG.values())]
    flags = ["--no-step0", "--at", "0", "50000", "200000", "--best", "50000", "--window", "25000", "50000",
             "--grid", "11", "--table-only", "--markdown"]  # fmt: skip
    res = _script(str(root), *flags, "--methods", *labels)  # leaves out broken__d before its grid is read
    assert res.returncode == 0, res.stderr[-2000:]
    table = _markdown(res.stdout)
    a, b, c, median = table["a"], table["b"], table["c"], table["median"]
    assert a["residual @ 50k F1"] == "0.700" and a["residual @ 200k F1"] == "-"
    assert b["plain @ 50k F1"] == "-" and b["plain wall min"] == "-"  # song b has no plain run
    assert b["residual wall min"] == f"{200_000 / 25 / 60:.1f}"  # wall time to the last step asked for
    assert c["plain wall min"] == "-"  # step 0 is the start: no time spent
    assert median["residual @ 50k F1"] == "0.700 (n=3)" and median["residual @ 200k F1"] == "0.950 (n=1)"
    assert median["plain @ 50k onset"] == "0.100 (n=1)" and median["plain @ 0k F1"] == "0.000 (n=2)"
    assert median["residual wall min"] == ""
    # best up to 50k: step 0 and evaluations after 50k do not count; a run that has not reached 50k has none
    assert a["residual best ≤ 50k"] == "0.800 @ 40k" and median["residual best ≤ 50k"] == "0.800 (n=3)"
    assert a["residual median 25k–50k"] == "0.700"  # of 0.4, 0.8, 0.7: not step 0, not 60k
    grid = "residual grid 11: prior → residual, diff (SE), above"
    assert a[grid] == "0.600 → 0.750, +0.150 (0.020), 10 of 11 @ 200k"
    assert b[grid].endswith("-0.050 (0.020), 10 of 11 @ 54.471k") and c[grid] == "-"
    assert median[grid] == "+0.050 (n=2)"
    header = next(iter(table.values()))
    assert {col.split(" @ ")[0] for col in header if " @ " in col} == set(labels)
    assert "d" not in table
    # a broken saved grid result names its file
    res = _script(str(root), *flags)
    assert res.returncode != 0 and "offsets_11.json: not valid JSON" in res.stderr, res.stderr[-2000:]
