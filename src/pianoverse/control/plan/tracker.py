"""The plan expert's controller: it tracks the song's reference, with its learned corrections, through the IK.

Each call (one control step ``t`` of the song):

1. **Step**: ``t`` is the caller's, or follows from the observation: the next step when its goal look-ahead
   continues the last one, else the song step whose look-ahead it shows (:class:`~.score.StepFinder`), so any
   state of the song can be labelled (a DAgger student's, a dataset frame).
2. **Fingertip targets** from the reference (:mod:`~.reference`) with the IK's geometry: a finger sent down goes
   to its key's press point (lowered by the learned depth correction) once it is over the key, as the IK does (a
   finger landing on the neighbour key sticks there) or where the learned ``force`` lifts that guard; a finger
   between notes hovers over its next key; the learned lateral correction shifts both.
3. **Slides**: each forearm slide gets its feed-forward command for the planned path (plus the learned path
   offset), and a two-step state correction towards the planned response (:meth:`~.slides.SlideModel.correction`):
   the feedback that brings a hand started elsewhere back onto the plan.
4. **IK**: the IK's own QP solves each hand's other joints for the fingertip targets with the slides pinned where
   the plan will have them after this step; the hand joints are commanded as the IK commands them.

A start away from the nominal one (``randomize_hand_positions``, ``hand_offset``) shifts a hand's base: the per-hand
offset between the observed and the modelled fingertips (as the IK measures it) moves the whole plan with it.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from pianoverse.control.ik import (
    ALONG_KEY_COST,
    HAND_BLOCKS,
    IDLE_COST,
    POSTURE_COST,
    SLIDE_COST,
    TIP_COST,
    IKController,
)
from pianoverse.control.plan.config import PlanConfig
from pianoverse.control.plan.model import SongPlan
from pianoverse.control.plan.score import StepFinder
from pianoverse.control.schedule import FINGERS_PER_HAND
from pianoverse.env import layout

# A thumb's targets lie this much further back along the key (-x) than the IK's thumb points: pressed, a thumb
# swings forward, and from the IK's points it ends in front of the key's front edge (where it presses nothing).
THUMB_BACK = 0.015


class PlanController:
    """Deterministic tracker of one song's :class:`~.model.SongPlan` (see the module docstring)."""

    name = "plan"

    def __init__(self, plan: SongPlan, ik: IKController, config: PlanConfig | None = None) -> None:
        self.plan = plan
        self.ik = ik
        self.config = config or PlanConfig()
        self.finder = StepFinder(plan.score, ik.env_options.n_steps_lookahead + 1)
        self._rows = ik.env_options.n_steps_lookahead + 1
        self._dt = float(ik.env_options.control_timestep)
        self._slide_models = plan.slide_models()
        self._posture = [_posture_costs(hand.hand.model, self.config.wrist_cost) for hand in ik.hands]
        self.reset()

    def reset(self, seed: int | None = None) -> None:
        """New episode (no randomness; ``seed`` is accepted for the policy API)."""
        del seed
        self._t = -1
        self._last_goal: np.ndarray | None = None
        self._last_x: list[float | None] = [None, None]
        self._pressing = np.zeros(layout.N_FINGERTIPS, dtype=bool)
        for hand in self.ik.hands:
            hand.warm = None

    def use(self, plan: SongPlan) -> None:
        """Track ``plan`` (the same song, other corrections) from the next step on, keeping the episode state."""
        if plan.score is not self.plan.score and plan.n_steps != self.plan.n_steps:
            raise ValueError("a tracker switches only between plans of its own song")
        self.plan = plan

    def get_state(self) -> tuple:
        """The tracker's episode state (with :func:`~.checkpoint.save`, what resumes an episode mid-way)."""
        warm = [None if h.warm is None else h.warm.copy() for h in self.ik.hands]
        goal = None if self._last_goal is None else self._last_goal.copy()
        return (self._t, goal, list(self._last_x), self._pressing.copy(), warm)

    def set_state(self, state: tuple) -> None:
        self._t, goal, last_x, pressing, warm = state
        self._last_goal = None if goal is None else goal.copy()
        self._last_x = list(last_x)
        self._pressing = pressing.copy()
        for hand, w in zip(self.ik.hands, warm, strict=True):
            hand.warm = None if w is None else w.copy()

    @property
    def step(self) -> int:
        """The song step of the last :meth:`act`."""
        return self._t

    @property
    def pressing(self) -> np.ndarray:
        """(10,) after :meth:`act`: the fingers sent down at this step."""
        return self._pressing.copy()

    def _locate(self, goal: np.ndarray, t: int | None) -> int:
        if t is None:
            continuing = self._last_goal is not None and np.array_equal(goal[:-1], self._last_goal[1:])
            if continuing:
                t = self._t + 1
            else:
                found = self.finder.find(goal, expected=0)  # a new episode, or a state out of one: earliest
                t = found if found is not None else self._t + 1
                self._restart()
        elif t != self._t + 1:
            self._restart()
        self._last_goal = goal
        return int(t)

    def _restart(self) -> None:
        """A state that does not continue the last one: forget the velocity estimate and the warm starts."""
        self._last_x = [None, None]
        self._pressing[:] = False
        for hand in self.ik.hands:
            hand.warm = None

    def act(self, obs: dict[str, np.ndarray], t: int | None = None) -> np.ndarray:
        """(39,) float32 action in [-1, 1] for observation ``obs`` at song step ``t`` (None: infer it)."""
        agent = np.asarray(obs[layout.AGENT_POS.key], dtype=np.float64)
        env_state = np.asarray(obs[layout.ENVIRONMENT_STATE.key], dtype=np.float64)
        goal = env_state[: self._rows * layout.GOAL_ROW_SIZE].reshape(self._rows, layout.GOAL_ROW_SIZE)
        self._t = t = self._locate(goal, t)
        tips = agent[layout.AGENT_POS["fingertip_positions"].slice].reshape(layout.N_FINGERTIPS, 3)
        targets, costs = self._targets(t, tips)
        action = np.zeros(layout.ACTION_DIM)
        for h, (hand, block) in enumerate(zip(self.ik.hands, HAND_BLOCKS, strict=True)):
            q = hand.hand.joints_from_obs(agent[layout.AGENT_POS[block].slice])
            sl = slice(h * FINGERS_PER_HAND, (h + 1) * FINGERS_PER_HAND)
            offset = np.mean(tips[sl] - hand.fingertips(q), axis=0)
            tx, ty = hand.hand.slide_qpos
            x_next = self.plan.slide_state(min(t + 1, self.plan.n_steps), h)[0] - offset[1]
            pin = (np.array([x_next, q[ty]]), np.array([self.config.slide_pin, SLIDE_COST]))
            q_ik = hand.solve(q, targets[sl] - offset, costs[sl], slides=pin, posture_cost=self._posture[h])
            q_cmd = q + hand.gains * (q_ik - q)
            residual = self.config.residual_gain * (q_ik[tx] - x_next)
            q_cmd[tx] = self._slide_command(h, t, float(q[tx]), float(offset[1])) + residual
            n = hand.hand.model.nu
            action[h * n : (h + 1) * n] = hand.hand.normalised_action(q_cmd)
        action[-1] = 1.0 if goal[0, -1] > 0.5 else -1.0
        return action.astype(np.float32)

    def _slide_command(self, h: int, t: int, x: float, offset: float) -> float:
        """The slide's command: feed-forward of the planned path, plus the feedback towards its planned state."""
        plan = self.plan
        pos, vel = plan.slide_state(min(t, plan.n_steps), h)
        last, self._last_x[h] = self._last_x[h], x
        v = vel if last is None else (x - last) / self._dt
        u = plan.slide_command(min(t, plan.n_steps - 1), h) if plan.n_steps else pos
        error = np.array([pos - offset - x, vel - v])
        return float(u - offset + self.config.feedback * self._slide_models[h].correction(error))

    def _targets(self, t: int, tips: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(10, 3) fingertip targets and per-axis weights at step ``t`` (see step 2 of the module docstring)."""
        ik, plan = self.ik, self.plan
        targets = np.zeros((layout.N_FINGERTIPS, 3))
        costs = np.zeros((layout.N_FINGERTIPS, 3))
        keys, press, dy, dz, force = plan.fingers_at(t)
        tolerance = ik.press_tolerance
        for f in range(layout.N_FINGERTIPS):
            k = int(keys[f])
            if k < 0:
                self._pressing[f] = False
                targets[f] = (0.0, 0.0, ik.idle_z)
                costs[f] = (0.0, 0.0, IDLE_COST)
                continue
            tol = ik.keys.half_size[k, 1] if self._pressing[f] else tolerance[k]
            front = ik.keys.centre[k, 0] + ik.keys.half_size[k, 0]
            over = force[f] or (abs(tips[f, 1] - ik.press_points[k, 1]) < tol and tips[f, 0] < front)
            self._pressing[f] = bool(press[f] and over)
            thumb = f % FINGERS_PER_HAND == 0
            points = ik.key_points(thumb, self._pressing[f])
            targets[f] = points[k]
            targets[f, 0] -= THUMB_BACK if thumb else 0.0
            targets[f, 1] += dy[f]
            if self._pressing[f]:
                targets[f, 2] += dz[f]
            costs[f] = (ALONG_KEY_COST * TIP_COST, TIP_COST, TIP_COST)
        return targets, costs


def _posture_costs(model, wrist_cost: float) -> np.ndarray:
    """Per-joint posture weights of the tracker's QP: the wrist's lateral joint (WRJ2) and the fingers' abduction
    (J4) cost ``wrist_cost`` to move (when above the IK's POSTURE_COST), so the QP brings a finger across the keys
    by the slide, the strong actuator."""
    import mujoco

    cost = np.full(model.nq, POSTURE_COST)
    if wrist_cost <= POSTURE_COST:
        return cost
    for j in range(model.njnt):
        name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, j) or ""
        if name.endswith(("WRJ2", "J4")) and not name.endswith("THJ4"):
            cost[model.jnt_qposadr[j]] = wrist_cost
    return cost


def plan_controller(plan: SongPlan, env: Any = None, config: PlanConfig | None = None) -> PlanController:
    """The tracker of ``plan`` for a built env (its task's kinematics) or, with none, a scene of its own."""
    ik = IKController.from_env(env) if env is not None else IKController(plan.env_options)
    return PlanController(plan, ik, config)
