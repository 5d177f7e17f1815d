"""Policy evaluation: replay a policy over song splits, score it, report it.

Library::

    from pianoverse.eval import evaluate, resolve_songs
    from pianoverse.policies.checkpoint import LAST_CHECKPOINT  # a run's last checkpoint, LeRobot's layout
    info = evaluate(str("outputs/train/fmt_cpu" / LAST_CHECKPOINT), resolve_songs("ood-20"), "out/ev")

CLI: ``pianoverse eval --policy DIR|REPO|zero|random --songs SPLITS_OR_IDS --out DIR [--episodes N]
[--workers N] [--batch-envs N] [--max-steps N] [--video] [--audio]``; ``--batch-envs N`` steps N episodes in
lockstep in one process with one batched policy call per control step (:mod:`~pianoverse.eval.lockstep`),
with the same numbers as one episode at a time. The same checkpoint also runs under LeRobot's own
evaluator, through the env plugin ``lerobot_env_pianoverse``::

    lerobot-eval --policy.path=DIR --env.type=pianoverse --env.task=robopianist/CMajorScaleTwoHands \\
        --eval.n_episodes=1 --eval.batch_size=1 --eval.use_async_envs=false

which writes LeRobot's ``eval_info.json`` (rewards and success only: LeRobot 0.6's ``rollout()`` reads no
``info`` key but ``is_success`` and has no hook for more, so the piano metrics are this package's job);
``pianoverse eval`` writes the same shape plus the piano metrics (per-step key P/R/F1, sustain, note onsets)
per song and per split, and a report.

Modules: :mod:`~pianoverse.eval.policy` (load and adapt policies), :mod:`~pianoverse.eval.rollout` (episodes,
traces, media), :mod:`~pianoverse.eval.lockstep` (batched episodes), :mod:`~pianoverse.eval.aggregate`
(eval_info.json), :mod:`~pianoverse.eval.report` (markdown, HTML, plots), :mod:`~pianoverse.eval.evaluate`
(the whole run), :mod:`~pianoverse.eval.config` (recipe).
"""

from __future__ import annotations

from typing import Any

__all__ = ["EvalConfig", "evaluate", "resolve_songs", "write_report", "build_eval_info", "load_eval_info"]

_LAZY = {
    "EvalConfig": "config",
    "evaluate": "evaluate",
    "resolve_songs": "evaluate",
    "write_report": "report",
    "build_eval_info": "aggregate",
    "load_eval_info": "aggregate",
}


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(f"{__name__}.{_LAZY[name]}"), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
