"""Build a follow / accompany run from names (score, performance, method, policy) and write its outputs.

``follow``: ``DIR/alignment.json``, one object per performed note-on (``perf_s``, ``pitch``, ``score_s``,
``tempo``, ``matched``). ``accompany``: ``DIR/metrics.json``, ``DIR/accompaniment.mid`` (the robot's actual key
presses), ``DIR/alignment.json`` (the follower on the solo), and with ``audio`` ``DIR/duet.wav`` (solo + robot).
"""

from __future__ import annotations

import io
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from pianoverse.accompany.metrics import Targets, accompaniment_metrics, asynchrony
from pianoverse.accompany.players import EnvPlayer, OraclePlayer
from pianoverse.accompany.session import DT, EventSource, SessionResult, accompany, n_steps_for
from pianoverse.atomic import atomic_write_bytes, atomic_write_json
from pianoverse.follow.followers import Estimate, make_follower
from pianoverse.follow.io import NoteEvent
from pianoverse.follow.score import HANDS, Score
from pianoverse.music.notes import to_mido

PLAYERS_HELP = (
    "ik (the OT-guided IK controller), oracle (plays the schedule exactly), or any `pianoverse eval` --policy"
)


def follow_summary(estimates: Sequence[Estimate]) -> dict[str, float]:
    """What ``pianoverse follow`` prints: how much matched, where it ended, the tempo range."""
    tempos = np.array([e.tempo for e in estimates])
    return {
        "notes": len(estimates),
        "matched_pct": float(np.mean([e.matched for e in estimates]) * 100),
        "final_score_s": float(estimates[-1].score_s),
        "final_tempo": float(tempos[-1]),
        "tempo_min": float(tempos.min()),
        "tempo_max": float(tempos.max()),
    }


def write_alignment(estimates: Sequence[Estimate], path: Path) -> Path:
    return atomic_write_json(path, [e.to_json() for e in estimates])


def run_follow(score: Score, events: Sequence[NoteEvent], out: Path, method: str, tempo_model: str) -> dict:
    """Follow ``events`` through ``score``; writes ``out/alignment.json`` and returns the summary."""
    if not events:
        raise ValueError("the performance has no note-ons")
    follower = make_follower(method, score, tempo_model)
    estimates = follower.follow(list(events))
    write_alignment(estimates, Path(out) / "alignment.json")
    return follow_summary(estimates)


def write_score_midi(part: Score, path: Path) -> Path:
    buf = io.BytesIO()
    to_mido(part.notes, title=part.name).save(file=buf)
    return atomic_write_bytes(path, buf.getvalue())


def make_player(policy: str, part: Score, n_steps: int, workdir: Path, device: str = "cpu") -> Any:
    """The player ``policy`` names; env players get an env whose episode is ``n_steps`` of live goal."""
    if policy == "oracle":
        return OraclePlayer(DT)
    from pianoverse.env import make

    task = write_score_midi(part, Path(workdir) / "accompaniment_score.mid")
    options = {"stretch": 1.0, "trim_silence": False, "max_episode_steps": n_steps + 1}
    env = make(str(task), options, render_mode=None)
    if policy == "ik":
        try:
            from pianoverse.control import IKController
        except ImportError as err:
            env.close()
            raise ValueError(f"--policy ik: the IK controller is not available here ({err})") from None
        return EnvPlayer(env, IKController.from_env(env), "ik")
    from pianoverse.eval.policy import PolicySpec, load_policy

    try:
        adapter = load_policy(PolicySpec(policy, device=device))
    except BaseException:
        env.close()
        raise
    return EnvPlayer(env, adapter, adapter.name)


def linear_map(score_s: np.ndarray, perf_s: np.ndarray) -> Callable[[np.ndarray], np.ndarray]:
    """Piecewise-linear score -> performance map, extended past the ends with the slope of the end segments."""
    k = min(4, len(score_s) - 1)
    lo = (perf_s[k] - perf_s[0]) / max(score_s[k] - score_s[0], 1e-9)
    hi = (perf_s[-1] - perf_s[-1 - k]) / max(score_s[-1] - score_s[-1 - k], 1e-9)

    def f(s: np.ndarray) -> np.ndarray:
        s = np.asarray(s, dtype=np.float64)
        out = np.interp(s, score_s, perf_s)
        out = np.where(s < score_s[0], perf_s[0] + (s - score_s[0]) * lo, out)
        return np.where(s > score_s[-1], perf_s[-1] + (s - score_s[-1]) * hi, out)

    return f


@dataclass
class AccompanyRun:
    metrics: dict
    result: SessionResult
    asynchrony_s: np.ndarray  # per matched accompaniment note: robot onset - where it belongs


def run_accompany(
    score: Score,
    solo_hand: str,
    source: EventSource,
    out: Path,
    *,
    policy: str = "ik",
    method: str = "hmm",
    tempo_model: str = "moving-average",
    lead_steps: int = 0,
    seed: int = 0,
    audio: bool = False,
    perf_time: Callable[[np.ndarray], np.ndarray] | None = None,
    targets: Targets | None = None,
    realtime: bool = False,
    n_steps: int | None = None,
    device: str = "cpu",
    recover: bool = True,
) -> AccompanyRun:
    """Accompany the ``solo_hand`` part of ``score``; writes the outputs of the module doc.

    Where the accompaniment belongs: ``targets`` when given (a synthetic performance with jumps), else the part
    through ``perf_time``, the true score -> performance map when it is known (a synthetic performance), else
    through parangonar's offline matching of the heard solo (needs a finished source). ``recover``: the
    follower finds a soloist who jumps (:mod:`pianoverse.follow.followers`).
    """
    if solo_hand not in HANDS:
        raise ValueError(f"--solo must be rh or lh, got {solo_hand!r}")
    solo = score.part(solo_hand)
    part = score.part("lh" if solo_hand == "rh" else "rh")
    if not solo.notes:
        raise ValueError(f"{score.name}: the {solo_hand} part has no notes to follow")
    if not part.notes:
        raise ValueError(
            f"{score.name}: the accompaniment ({'lh' if solo_hand == 'rh' else 'rh'}) has no notes"
        )
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    if n_steps is None:
        n_steps = n_steps_for(solo, part, source.last_s)
    follower = make_follower(method, solo, tempo_model, recover)
    player = make_player(policy, part, n_steps, out, device)
    result = accompany(
        follower, part, source, player, n_steps, lead_steps=lead_steps, seed=seed, realtime=realtime
    )
    if not result.solo_events:
        raise ValueError("no solo note was heard: nothing to accompany")
    if targets is None and perf_time is None:
        from pianoverse.follow.evaluate import reference_map

        perf_time = linear_map(*reference_map(solo, result.solo_events))
    if targets is None:
        targets = Targets.mapped(part, perf_time)
    metrics = accompaniment_metrics(targets, result.activation, result.robot_onsets, result.dt)
    asyn = asynchrony(targets, result.robot_onsets)
    metrics.update(
        {
            "policy": player.name,
            "method": method,
            "tempo_model": tempo_model,
            "solo": solo_hand,
            "score": score.name,
        }
    )
    from pianoverse.env.media import write_json, write_midi

    write_json(metrics, out / "metrics.json")
    write_midi(result.messages, out / "accompaniment.mid")
    write_alignment(result.estimates, out / "alignment.json")
    if audio:
        write_duet_wav(result, out / "duet.wav")
    return AccompanyRun(metrics, result, asyn)


def write_duet_wav(result: SessionResult, path: Path) -> Path:
    """Solo (as heard) plus the robot's notes, rendered by robopianist's FluidSynth path."""
    from robopianist.music import midi_message as mm

    from pianoverse.env.media import synthesize, write_wav

    msgs = list(result.messages)
    for e in result.solo_events:
        msgs.append(mm.NoteOn(e.pitch, e.velocity, e.perf_s))
        msgs.append(mm.NoteOff(e.pitch, e.offset_s if e.offset_s else e.perf_s + 0.3))
    duration = len(result.activation) * result.dt
    return write_wav(synthesize(msgs, duration), path)
