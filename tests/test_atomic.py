"""pianoverse.atomic: a write that fails or is killed leaves the old target (or none), never half of a new one."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from pianoverse.atomic import atomic_dir, atomic_file, atomic_write_json, is_temp, leftovers


def test_atomic_file_replaces_on_success_and_keeps_the_suffix(tmp_path: Path) -> None:
    target = tmp_path / "sub" / "trace.npz"
    with atomic_file(target) as tmp:
        assert tmp.parent == target.parent and tmp.name.endswith(".npz") and is_temp(tmp)
        np.savez_compressed(tmp, x=np.arange(3))  # numpy appends .npz unless the name already ends in it
        assert not target.exists()
    assert np.load(target)["x"].tolist() == [0, 1, 2]
    assert sorted(p.name for p in target.parent.iterdir()) == ["trace.npz"]
    umask = os.umask(0)
    os.umask(umask)
    assert target.stat().st_mode & 0o777 == 0o666 & ~umask  # like any new file, not mkstemp's private 0600


def test_atomic_file_exception_leaves_the_old_target(tmp_path: Path) -> None:
    target = atomic_write_json(tmp_path / "info.json", {"v": 1})
    with pytest.raises(RuntimeError, match="boom"), atomic_file(target) as tmp:
        tmp.write_text('{"v": 2, "half')
        raise RuntimeError("boom")
    assert target.read_text() == '{\n  "v": 1\n}\n'
    assert leftovers(target) == [] and sorted(p.name for p in tmp_path.iterdir()) == ["info.json"]


def test_atomic_dir_swaps_a_complete_folder_and_keeps_the_old_one_on_error(tmp_path: Path) -> None:
    target = tmp_path / "ds"
    with atomic_dir(target) as tmp:
        (tmp / "a.txt").write_text("old")
    with pytest.raises(ValueError), atomic_dir(target) as tmp:
        (tmp / "a.txt").write_text("new, half written")
        raise ValueError("the writer failed")
    assert (target / "a.txt").read_text() == "old"
    with atomic_dir(target) as tmp:  # replace=True: the complete new folder replaces the old one
        (tmp / "b.txt").write_text("new")
    assert sorted(p.name for p in target.iterdir()) == ["b.txt"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ds"]  # no temp or old copy left


def test_atomic_dir_first_writer_wins_without_replace(tmp_path: Path) -> None:
    target = tmp_path / "entry"
    with atomic_dir(target, replace=False) as tmp:
        (tmp / "done.json").write_text("first")
    with atomic_dir(target, replace=False) as tmp:
        (tmp / "done.json").write_text("second")
    assert (target / "done.json").read_text() == "first"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["entry"]


def test_atomic_dir_create_false_lets_the_writer_make_the_folder(tmp_path: Path) -> None:
    target = tmp_path / "dataset"
    with atomic_dir(target, create=False) as tmp:
        assert not tmp.exists() and is_temp(tmp)
        tmp.mkdir()  # as LeRobot's writers do: they refuse an existing root
        (tmp / "info.json").write_text("{}")
    assert (target / "info.json").is_file()


def _killed_mid_write(tmp_path: Path, body: str) -> None:
    """Run ``body`` in a child that stops itself (SIGKILL) inside the atomic block, as a kill would."""
    script = textwrap.dedent(
        f"""
        import os, signal
        from pathlib import Path
        from pianoverse.atomic import atomic_dir, atomic_file
        root = Path({str(tmp_path)!r})
        {body}
        """
    )
    res = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120)
    assert res.returncode == -signal.SIGKILL, res.stderr[-2000:]


@pytest.mark.skipif(os.name != "posix", reason="SIGKILL")
def test_a_kill_inside_the_block_leaves_the_old_target_and_a_findable_leftover(tmp_path: Path) -> None:
    atomic_write_json(tmp_path / "cell.json", {"done": True})
    _killed_mid_write(
        tmp_path,
        "with atomic_file(root / 'cell.json') as tmp:\n"
        "            tmp.write_text('{\"do')\n"
        "            os.kill(os.getpid(), signal.SIGKILL)",
    )
    assert (tmp_path / "cell.json").read_text() == '{\n  "done": true\n}\n'
    (left,) = leftovers(tmp_path / "cell.json")
    assert left.name.startswith(".cell.json.") and left.name.endswith(".tmp.json")

    (tmp_path / "out").mkdir()
    (tmp_path / "out" / "old.txt").write_text("published")
    _killed_mid_write(
        tmp_path,
        "with atomic_dir(root / 'out') as tmp:\n"
        "            (tmp / 'new.txt').write_text('half')\n"
        "            os.kill(os.getpid(), signal.SIGKILL)",
    )
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == ["old.txt"]
    assert len(leftovers(tmp_path / "out")) == 1 and leftovers(tmp_path / "outer") == []


def test_is_temp_tells_temp_names_from_ordinary_hidden_files() -> None:
    assert is_temp(".file-000.parquet.k2j3x9_a.tmp.parquet")
    assert is_temp(".rp1m-plus-plus-tiny.ab12cd34.tmp") and is_temp(".out.ab12cd34.old")
    assert not is_temp(".gitattributes") and not is_temp(".cache") and not is_temp("file.tmp")
    assert not is_temp(".x.json.ab12cd34.tmp.npz")  # the suffix is not the target's
