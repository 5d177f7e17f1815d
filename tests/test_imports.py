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
