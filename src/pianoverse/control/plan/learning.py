"""Learning the plan's corrections on the deterministic simulator: iterative learning control, window by window.

The env is deterministic for a seed, so replaying the same reference gives the same episode, and an error seen
at a step is seen again unless the reference changes there. The update is task-space learning control,
``u_{k+1}(t) = u_k(t) - g L e_k(t)``, with the errors measured on what the score asks for (not on joint targets: a
joint reference at the IK's press points, below the key's travel, can never be reached):

* **lateral**: a note whose key is not down at one of its goal rows moves its finger's targets across the keys by
  minus its fingertip's mean error across the key over those rows (the finger lags its target, so the target
  leads it onto the key);
* **depth**: a note sent down but not fully pressed is sent DEPTH_STEP deeper; one held up by the IK's
  tolerance across the key while within FORCE_ACROSS half key widths of it is sent down anyway (``force``);
* **timing**: a note whose first goal row is missed is sent down a step earlier; a key that stays down after its
  note is let go of a step earlier; a key that goes down before its note's onset is sent down a step later;
* **slides**: each hand's slide command moves by minus SLIDE_GAIN times the mean error across the keys of the
  hand's fingers due in the window.

With contacts a small change of the reference can change the replay a lot, so the step size ``g`` is chosen on
the simulator, in time order. The episode is cut into windows of WINDOW steps; from a checkpoint at each window's
start (:mod:`~.checkpoint`) the window and the MARGIN steps after it are played with the corrections so far and
with each of CANDIDATES (the update at a step size, its lateral part given to the fingers or to the hand's slide:
both at once would move the finger twice), and the one with the most per-step key F1 over those steps is kept (the
corrections so far when none beats them). Every correction acts at its own step only, so the episode before a
window is exactly the one already chosen, and the replay of the whole song reproduces the chosen windows. One
iteration is one such pass over the song; :func:`learn` keeps the best iteration.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from pianoverse.control.plan import checkpoint
from pianoverse.control.plan.config import PlanConfig
from pianoverse.control.plan.model import Corrections, SongPlan
from pianoverse.control.plan.outcome import MISS_KINDS, Outcome, misses, rollout
from pianoverse.control.plan.reference import PRESS_LEAD
from pianoverse.control.schedule import FINGERS_PER_HAND
from pianoverse.env import layout
from pianoverse.metrics import per_step_prf

WINDOW = 10  # steps per search window
MARGIN = 8  # steps after a window that also count towards its score
# The update's candidates tried in each window: (step size, what moves across the keys: the fingers or the hand).
CANDIDATES = ((1.0, "fingers"), (2.0, "fingers"), (1.0, "hand"), (2.0, "hand"))
MAX_LEAD = 3  # steps a note may be sent down early, at most
MAX_RELEASE = 2  # steps a note may be let go of early, at most
MAX_LATERAL = 0.02  # m: the largest lateral correction
MAX_DEPTH = 0.012  # m: the deepest press correction
MAX_SLIDE = 0.03  # m: the largest slide command correction
MIN_ERROR = 0.002  # m: a lateral error below this is left alone
FORCE_ACROSS = 1.2  # a finger held up within this many half key widths across its key may be sent down anyway


@dataclass
class Iteration:
    """What one iteration's episode reached (``errors``: its task-space errors, see :func:`tracking_errors`)."""

    index: int
    f1: float
    onset_f1: float
    precision: float
    recall: float
    misses: dict[str, float]
    errors: dict[str, float]
    cpu_s: float

    def to_dict(self) -> dict[str, Any]:
        return {k: getattr(self, k) for k in self.__dataclass_fields__}


def tracking_errors(outcome: Outcome, plan: SongPlan, key_y: np.ndarray) -> dict[str, float]:
    """``lateral_m``: mean |fingertip - key| across the keys over every played note's goal rows; ``key_deficit``:
    mean missing key travel (0 when down) over the goal key-steps; ``false_rate``: keys down that the goal holds
    up, per goal key-step."""
    lateral = []
    for n, f in zip(plan.fingering.notes, plan.fingering.fingers, strict=True):
        rows = np.arange(n.start, min(n.end, outcome.n_steps))
        if f >= 0 and rows.size:
            lateral.append(np.abs(outcome.tips[rows, f, 1] - key_y[n.key]))
    goal = outcome.goal
    deficit = np.where(outcome.down, 0.0, 1.0 - np.clip(outcome.travel, 0.0, 1.0))[goal]
    return {
        "lateral_m": float(np.mean(np.concatenate(lateral))) if lateral else 0.0,
        "key_deficit": float(deficit.mean()) if deficit.size else 0.0,
        "false_rate": float((outcome.down & ~goal).sum() / max(int(goal.sum()), 1)),
    }


@dataclass
class _Steps:
    """What a run of steps recorded (rows = steps t0 .. t0 + n - 1; the state after each step)."""

    t0: int
    goal: np.ndarray
    down: np.ndarray
    travel: np.ndarray
    tips: np.ndarray
    sent: np.ndarray

    def score(self) -> float:
        return float(per_step_prf(self.goal, self.down)[2].sum()) if len(self.goal) else 0.0


def _run(env: Any, ctrl, obs: dict, n: int, save_at: int | None = None):
    """Step ``n`` steps (fewer at the episode's end); returns (steps, obs, done, checkpoint after ``save_at`` steps)."""
    state_sl = layout.ENVIRONMENT_STATE["piano_state"].slice
    tip_sl = layout.AGENT_POS["fingertip_positions"].slice
    t0 = ctrl.step + 1
    rows: dict[str, list] = {k: [] for k in ("goal", "down", "travel", "tips", "sent")}
    saved, done = None, False
    for i in range(n):
        action = ctrl.act(obs)
        rows["sent"].append(ctrl.pressing)
        obs, _, term, trunc, info = env.step(action)
        rows["goal"].append(np.asarray(info["goal_keys"], dtype=bool))
        rows["down"].append(np.asarray(info["key_activation"], dtype=bool))
        rows["travel"].append(np.asarray(obs[layout.ENVIRONMENT_STATE.key][state_sl], dtype=np.float64))
        rows["tips"].append(np.asarray(obs[layout.AGENT_POS.key][tip_sl], dtype=np.float64).reshape(-1, 3))
        done = bool(term or trunc)
        if save_at is not None and i + 1 == save_at:
            saved = (checkpoint.save(env), ctrl.get_state(), obs, done)
        if done:
            break
    steps = _Steps(t0, *(np.array(rows[k]) for k in ("goal", "down", "travel", "tips", "sent")))
    return steps, obs, done, saved


def _delta(
    plan: SongPlan, c: Corrections, steps: _Steps, w1: int, key_y: np.ndarray, key_half: np.ndarray
) -> Corrections | None:
    """The learning-control update from the window [steps.t0, w1) (see the module docstring), or None if nothing."""
    ref, notes = plan.reference, plan.fingering.notes
    w0 = steps.t0
    d = Corrections.zeros(len(notes), plan.n_steps)
    err: dict[int, list[float]] = {}
    hand_err: list[list[float]] = [[], []]
    changed = False
    for r in range(min(w1, w0 + len(steps.goal)) - w0):
        t = w0 + r
        for f in np.flatnonzero(ref.key[t] >= 0):
            k, i = int(ref.key[t, f]), int(ref.note[t, f])
            n = notes[i]
            if not (n.start <= t < n.end and steps.goal[r, k]):
                continue
            e = float(steps.tips[r, f, 1] - key_y[k])
            hand_err[f // FINGERS_PER_HAND].append(e)
            if steps.down[r, k]:
                continue
            err.setdefault(f, []).append(e)
            sent = steps.sent[r, f] or (r > 0 and steps.sent[r - 1, f])
            rows = np.flatnonzero(ref.note[w0:w1, f] == i) + w0
            if sent:
                d.dz[rows, f], changed = -1.0, True
            elif abs(e) < FORCE_ACROSS * key_half[k] and ref.press[t, f]:
                d.force[rows, f], changed = 1, True
            if t == n.start and n.start - PRESS_LEAD - c.lead[i] - 1 >= w0:
                d.lead[i], changed = 1, True
    for f, es in err.items():
        e = float(np.mean(es))
        if abs(e) > MIN_ERROR:
            rows = np.flatnonzero(ref.key[w0:w1, f] >= 0) + w0
            d.dy[rows, f], changed = -e, True
    for h in range(2):
        if hand_err[h] and abs(float(np.mean(hand_err[h]))) > MIN_ERROR:
            d.du[w0:w1, h], changed = -float(np.mean(hand_err[h])), True
    changed |= _timing_from_false_presses(plan, c, d, steps, w1)
    return d if changed else None


def _timing_from_false_presses(
    plan: SongPlan, c: Corrections, d: Corrections, steps: _Steps, w1: int
) -> bool:
    """Let go earlier of a note whose key stays down after it; send later a note whose key goes down early."""
    notes, w0, changed = plan.fingering.notes, steps.t0, False
    rows = min(w1 - w0, len(steps.goal))
    false = steps.down[:rows] & ~steps.goal[:rows]
    keys = set(np.flatnonzero(false.any(axis=0)))
    for i, (n, f) in enumerate(zip(notes, plan.fingering.fingers, strict=True)):
        if f < 0 or n.key not in keys:
            continue
        ts = np.flatnonzero(false[:, n.key]) + w0
        if any(n.end <= t < n.end + 2 for t in ts) and n.end - c.release[i] - 1 >= w0:
            d.release[i], changed = 1, True
        elif any(n.start - 2 <= t < n.start for t in ts) and n.start - PRESS_LEAD - c.lead[i] >= w0:
            d.lead[i], changed = -1, True
    return changed


def _apply(c: Corrections, d: Corrections, gain: float, mover: str, config: PlanConfig) -> Corrections:
    """``c`` plus the update ``d`` at step size ``gain``; the lateral part moves the fingers or the hand."""
    new = c.copy()
    if mover == "fingers":
        new.dy = np.clip(c.dy + gain * config.lateral_gain * d.dy, -MAX_LATERAL, MAX_LATERAL)
        new.force = np.maximum(c.force, d.force).astype(np.int8)
    else:
        new.du = np.clip(c.du + gain * config.slide_gain * d.du, -MAX_SLIDE, MAX_SLIDE)
    new.dz = np.clip(c.dz + gain * config.depth_step * d.dz, -MAX_DEPTH, 0.0)
    new.lead = np.clip(c.lead + d.lead, -1, MAX_LEAD)
    new.release = np.clip(c.release + d.release, 0, MAX_RELEASE)
    return new


def sweep(env: Any, plan: SongPlan, ik, config: PlanConfig) -> Corrections:
    """One pass of the windowed search over the song (see the module docstring): the corrections it keeps."""
    from pianoverse.control.plan.tracker import PlanController

    key_y, key_half = ik.press_points[:, 1], ik.keys.half_size[:, 1]
    c = plan.corrections
    ctrl = PlanController(plan, ik, config)
    obs, _ = env.reset(seed=0)
    ctrl.reset(0)
    t, done = 0, False
    while not done and t < plan.n_steps:
        w1 = min(t + WINDOW, plan.n_steps)
        start = (checkpoint.save(env), ctrl.get_state(), obs)
        horizon = min(w1 + MARGIN, plan.n_steps) - t
        steps, _, _, best_next = _run(env, ctrl, obs, horizon, save_at=w1 - t)
        best_score, best_c = steps.score(), c
        delta = _delta(ctrl.plan, c, steps, w1, key_y, key_half) if best_score < len(steps.goal) else None
        for gain, mover in CANDIDATES if delta is not None else ():
            cand = _apply(c, delta, gain, mover, config)
            checkpoint.restore(env, start[0])
            ctrl.use(plan.with_corrections(cand))
            ctrl.set_state(start[1])
            steps, _, _, nxt = _run(env, ctrl, start[2], horizon, save_at=w1 - t)
            if steps.score() > best_score + 1e-9:
                best_score, best_c, best_next = steps.score(), cand, nxt
        c = best_c
        ctrl.use(plan.with_corrections(c))
        env_state, ctrl_state, obs, done = best_next
        checkpoint.restore(env, env_state)
        ctrl.set_state(ctrl_state)
        t = w1
    return c


def learn(
    env: Any,
    plan: SongPlan,
    ik,
    config: PlanConfig,
    start: tuple[int, Corrections, list[Iteration]] | None = None,
    on_iteration: Callable[[Iteration, SongPlan, bool], None] | None = None,
) -> tuple[SongPlan, list[Iteration]]:
    """Run iterations ``len(history) .. config.iterations`` and return the best plan and every iteration's record.

    Iteration 0 plays the plan as computed; iteration ``k`` is one :func:`sweep` from the best iteration so far.
    ``start``: (best iteration index, its corrections, the history so far) of a run to resume. ``on_iteration(
    record, plan_of_that_iteration, is_best)`` is called after each one (the saver).
    """
    from pianoverse.control.plan.tracker import PlanController

    key_y = ik.press_points[:, 1]
    best_index, best_c, history = start if start is not None else (0, plan.corrections, [])
    best_f1 = history[best_index].f1 if history else -1.0
    for k in range(len(history), config.iterations + 1):
        c0 = time.process_time()
        current = best_c if not history else sweep(env, plan.with_corrections(best_c), ik, config)
        candidate = plan.with_corrections(current)
        outcome = rollout(env, PlanController(candidate, ik, config))
        record = _record(k, outcome, candidate, key_y, time.process_time() - c0)
        history.append(record)
        is_best = record.f1 > best_f1
        if is_best:
            best_index, best_c, best_f1 = k, current, record.f1
        if on_iteration is not None:
            on_iteration(record, candidate, is_best)
    return plan.with_corrections(best_c), history


def _record(k: int, outcome: Outcome, plan: SongPlan, key_y: np.ndarray, cpu_s: float) -> Iteration:
    m = outcome.metrics
    counts = misses(outcome, plan)
    n = max(sum(counts.values()), 1)
    return Iteration(
        index=k,
        f1=float(m["f1"]),
        onset_f1=float(m["onset_f1"]),
        precision=float(m["precision"]),
        recall=float(m["recall"]),
        misses={kind: counts[kind] / n for kind in MISS_KINDS},
        errors=tracking_errors(outcome, plan, key_y),
        cpu_s=cpu_s,
    )
