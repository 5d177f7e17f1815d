"""experiments/demo_seeds/demo_seeds.py --table-only on summaries written here: one row per seed, the spread row
(mean ± sample SD, range) per recipe, the reference rows once, and a clear error for a folder with no summary."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pianoverse

REPO = Path(pianoverse.__file__).resolve().parents[2]
SCRIPT = REPO / "experiments" / "demo_seeds" / "demo_seeds.py"


def _group(f1: float, onset: float = 0.1) -> dict:
    return {"f1_mean": f1, "f1_median": f1, "onset_f1_mean": onset, "n_songs": 3}


def _summary(out: Path, seed: int, f1_in: float, f1_ood: float, rounds: int) -> None:
    out.mkdir(parents=True, exist_ok=True)
    ref = {
        "zero": {"in": _group(0.013), "ood": _group(0.003)},
        "plan": {"in": _group(0.894), "ood": _group(0.799)},
    }
    summary = {"seed": seed, "dagger_rounds": rounds, "wall_s": 600.0 + seed % 10,
               "f1": {"in": _group(f1_in), "ood": _group(f1_ood)}, "reference_f1": ref}  # fmt: skip
    (out / f"demo_summary_seed{seed}.json").write_text(json.dumps(summary))


def _table(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, str(SCRIPT), "--table-only", *args], capture_output=True, text=True
    )


def test_the_table_has_each_seed_and_the_spread_of_each_recipe(tmp_path) -> None:
    for seed, f1 in ((1000, 0.5), (1001, 0.7), (1002, 0.6)):
        _summary(tmp_path / "two", seed, f1, 0.08, 2)
    _summary(tmp_path / "six", 1000, 0.8, 0.07, 6)
    proc = _table("--recipe", "two.yaml", "--out", str(tmp_path / "two"),
                  "--recipe", "six.yaml", "--out", str(tmp_path / "six"))  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    lines = proc.stdout.splitlines()
    assert "| two | 1001 | 2 | 0.700 | 0.100 | 0.080 | 601 |" in lines
    assert (
        "| **two** | **3 seeds** | 2 | **0.600 ± 0.100 (0.500–0.700)** | 0.100 ± 0.000 (0.100–0.100) |"
        in proc.stdout
    )
    assert "| **six** | **1 seed** | 6 | **0.800** | 0.100 | 0.070 | |" in lines
    assert "zero 0.013 in / 0.003 ood; plan 0.894 in / 0.799 ood" in proc.stdout


def test_a_folder_without_summaries_is_named_in_one_line(tmp_path) -> None:
    proc = _table("--recipe", "r.yaml", "--out", str(tmp_path / "empty"))
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert f"{tmp_path / 'empty'}: no demo_summary_seed<N>.json" in proc.stderr
