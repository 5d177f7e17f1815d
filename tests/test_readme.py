"""The README stays true: its layout table is the layout module's, and every command it lists exists."""

from __future__ import annotations

import re
from pathlib import Path

from typer.testing import CliRunner

from pianoverse.env import layout

README = Path(__file__).resolve().parents[1] / "README.md"


def _layout_rows() -> list[str]:
    rows = ["| feature | slice | start | size | meaning |", "|---|---|---|---|---|"]
    for r in layout.table():
        rows.append(f"| `{r['feature']}` | `{r['name']}` | {r['start']} | {r['size']} | {r['meaning']} |")
    return rows


def test_readme_layout_table_matches_layout_module() -> None:
    text = README.read_text()
    block = text.split("<!-- layout-table:start -->")[1].split("<!-- layout-table:end -->")[0]
    assert [line for line in block.strip().splitlines()] == _layout_rows()


def test_readme_commands_exist() -> None:
    from pianoverse.cli import app

    commands = sorted(set(re.findall(r"`pianoverse ([a-z][a-z-]*(?: [a-z][a-z-]*)?)", README.read_text())))
    assert len(commands) > 10
    runner = CliRunner()
    for cmd in commands:
        result = runner.invoke(app, [*cmd.split(), "--help"])
        assert result.exit_code == 0, f"README lists `pianoverse {cmd}` but it fails: {result.output[-400:]}"


def test_readme_cpu_lerobot_train_example_uses_the_cpu_preset() -> None:
    """The CPU `lerobot-train` example must not train the 123M paper model: its size flags are fmt-cpu-small's."""
    import json

    preset = json.loads((README.parent / "policies" / "presets" / "fmt-cpu-small.json").read_text())
    text = README.read_text().replace("\\\n", " ")
    examples = [
        line for line in text.splitlines() if line.startswith("lerobot-train ") and "device=cpu" in line
    ]
    assert examples, "README has no CPU lerobot-train example"
    for line in examples:
        flags = dict(f.lstrip("-").split("=", 1) for f in line.split()[1:] if f.startswith("--"))
        for key in ("dim", "n_layers", "n_heads"):
            assert flags.get(f"policy.{key}") == str(preset[key]), (key, line)
