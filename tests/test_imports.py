"""The package's import graph: no circle between modules (lazy imports inside functions included), and
``import pianoverse`` stays cheap while registering the gym env."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

SRC = Path(__file__).resolve().parents[1] / "src"


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(SRC).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def import_graph() -> dict[str, set[str]]:
    """module -> the pianoverse modules it imports anywhere in its body (packages' own __init__ excluded)."""
    modules = {_module_name(p): p for p in SRC.rglob("*.py")}
    graph: dict[str, set[str]] = {}
    for name, path in modules.items():
        deps: set[str] = set()
        for node in ast.walk(ast.parse(path.read_text())):
            targets: list[str] = []
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                targets = [f"{node.module}.{a.name}" for a in node.names] + [node.module]
            for t in targets:
                while t and t not in modules:
                    t = t.rpartition(".")[0]
                if t.startswith("pianoverse") and t != name and not name.startswith(t + "."):
                    deps.add(t)
        graph[name] = deps
    return graph


def find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(n: str) -> list[str] | None:
        state[n] = 1
        stack.append(n)
        for d in sorted(graph.get(n, ())):
            if state.get(d) == 1:
                return stack[stack.index(d) :] + [d]
            if d not in state and (c := visit(d)):
                return c
        stack.pop()
        state[n] = 2
        return None

    for n in sorted(graph):
        if n not in state and (c := visit(n)):
            return c
    return None


def test_no_import_circle_inside_src() -> None:
    graph = import_graph()
    assert "pianoverse.data.episodes" in graph
    cycle = find_cycle(graph)
    assert cycle is None, " -> ".join(cycle or [])


def test_cycle_finder_finds_a_planted_circle() -> None:
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert find_cycle({"a": {"b"}, "b": set()}) is None


def test_import_pianoverse_registers_the_env_without_heavy_imports() -> None:
    code = (
        "import sys, gymnasium, pianoverse\n"
        "heavy = [m for m in ('mujoco', 'torch', 'dm_control', 'robopianist', 'lerobot') if m in sys.modules]\n"
        "assert not heavy, heavy\n"
        "env = gymnasium.make('pianoverse/Piano-v0', task='robopianist/CMajorScaleTwoHands',"
        " options={'max_episode_steps': 3})\n"
        "obs, _ = env.reset(seed=0)\n"
        "assert obs['agent_pos'].shape == (76,)\n"
        "print('ok')\n"
    )
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    # pyfluidsynth may print where it found libfluidsynth on import: the script's own answer is the last line
    assert res.returncode == 0 and res.stdout.strip().splitlines()[-1:] == ["ok"], res.stderr[-2000:]


def test_policy_folders_import_only_shared_policy_code() -> None:
    """LeRobot's layout: a policy imports ``pianoverse.policies.<shared>``, never another policy's folder."""
    from pianoverse.policies import POLICY_TYPES

    graph = import_graph()
    for kind in POLICY_TYPES:
        own = f"pianoverse.policies.{kind}"
        for mod, deps in graph.items():
            if mod == own or mod.startswith(own + "."):
                others = [
                    d
                    for d in deps
                    if any(d.startswith(f"pianoverse.policies.{o}") for o in POLICY_TYPES if o != kind)
                ]
                assert not others, f"{mod} imports {others}"


def _top_level_names(path: Path) -> set[str]:
    """Names a module defines at its top level (functions, classes, assignments, imports)."""
    names: set[str] = set()
    for node in ast.parse(path.read_text()).body:
        if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef | ast.ClassDef):
            names.add(node.name)
        elif isinstance(node, ast.Assign | ast.AnnAssign):
            for target in node.targets if isinstance(node, ast.Assign) else [node.target]:
                names.update(n.id for n in ast.walk(target) if isinstance(n, ast.Name))
        elif isinstance(node, ast.Import | ast.ImportFrom):
            names.update((a.asname or a.name).split(".")[0] for a in node.names)
    return names


def unresolved_imports(paths: list[Path]) -> list[str]:
    """``from pianoverse.x import y`` lines (lazy ones included) whose module or name does not exist in src/."""
    bad = []
    for path in paths:
        for node in ast.walk(ast.parse(path.read_text())):
            if not (
                isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("pianoverse")
            ):
                continue
            base = SRC.joinpath(*node.module.split("."))
            module = base / "__init__.py" if base.is_dir() else base.with_suffix(".py")
            if not module.is_file():
                bad.append(f"{path.name}:{node.lineno}: no module {node.module}")
                continue
            defined = _top_level_names(module)
            for alias in node.names:
                if (
                    alias.name not in defined
                    and not (base / alias.name).exists()
                    and not (base / f"{alias.name}.py").is_file()
                ):
                    bad.append(f"{path.name}:{node.lineno}: {node.module} has no {alias.name}")
    return bad


def test_benchmarks_and_scripts_import_what_exists() -> None:
    """The benchmarks and studies are not run by the suite; their imports of the package must still resolve."""
    root = SRC.parent
    globs = ("benchmarks/*.py", "experiments/**/*.py", "scripts/*.py", "recipes/*.py")
    paths = sorted(p for pattern in globs for p in root.glob(pattern))
    assert any(p.parent.name == "benchmarks" for p in paths)
    assert any(p.parent.parent.name == "experiments" for p in paths)
    assert unresolved_imports(paths) == []


def test_unresolved_import_finder_finds_a_removed_module(tmp_path: Path) -> None:
    bad = tmp_path / "bench.py"
    bad.write_text(
        "def main():\n    from pianoverse.yamlfile import read_mapping\n    from pianoverse.config import nope\n"
    )
    assert unresolved_imports([bad]) == [
        "bench.py:2: no module pianoverse.yamlfile",
        "bench.py:3: pianoverse.config has no nope",
    ]
