"""The IK specialist: an OT-guided inverse-kinematics controller that plays any song without learning.

Use::

    from pianoverse.control import IKController

    ctrl = IKController.from_env(env)        # env: pianoverse/Piano-v0 (gym wrapper or PianoEnv)
    # or IKController(env_options)           # builds its own copy of the scene (no env needed)
    ctrl.reset(seed)
    action = ctrl.act(obs)                   # (39,) float32 in [-1, 1], the env's normalised action

How it gets what it needs: everything comes from the observation (fingertips, the 46 hand joints, the goal
look-ahead) plus a kinematic model of the two hands and the key geometry, which the controller compiles once
from robopianist's own entities (:mod:`pianoverse.control.hands`). ``from_env`` takes them from the env's task;
the plain constructor builds a scene with the same :class:`~pianoverse.env.options.EnvOptions` (about a second).
So the controller can act on, and label, any state: an env rollout, a student's rollout (DAgger), a dataset frame.

Each call (``t`` = calls since ``reset``):

1. **Assignment** (:mod:`pianoverse.control.schedule`): the notes of the look-ahead are assigned to fingers with
   the OT solver, look-ahead aware and persistent (a finger keeps its note; a re-struck key is released first).
2. **Targets**: a finger whose note starts within ``press_lead`` steps (or is sounding) goes to its key's press
   point: a point on the front part of the key, PRESS_DEPTH below the fully pressed key surface; a finger
   whose note comes later hovers HOVER_HEIGHT above that key; the others only keep a height above the keys
   (a z-only task, so the hand can still translate). The score is led by ``press_lead`` steps to beat the
   position servos' lag. With ``lift_wrong``, a free finger over a key that is down while the goal holds it up
   (the observation's key states) is lifted: a finger pressed into a key holds its hand by friction.
3. **IK**: per hand, ITERATIONS steps of mink's QP differential IK (fingertip position tasks, a posture
   regulariser, the J1 = J2 coupling the tendon actuators impose, joint limits as constraints) over the 23 dofs,
   forearm slides included: the slides carry the hand to its keys.
4. **Action**: the solved joints, SERVO_GAIN-extrapolated from the current pose, mapped to actuator targets
   (tendon actuators get J1 + J2) and normalised to [-1, 1]; sustain copies the goal's sustain.

Deterministic: no randomness at all; ``reset(seed)`` only clears the plan. An observation that does not follow
the previous one (its look-ahead is not the previous look-ahead shifted by a step) starts a new plan, so a
labeller that is never reset still labels each episode as if it had been.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

import mink
import mujoco
import numpy as np

from pianoverse.config import json_options, known_options
from pianoverse.control.hands import HandModel, KeyGeometry, hand_model, key_geometry
from pianoverse.control.schedule import FINGERS_PER_HAND, MIN_LIFT_STEPS, Schedule
from pianoverse.env import layout
from pianoverse.errors import InputError

HAND_BLOCKS = ("rh_joints", "lh_joints")  # the observation's joint block of each hand, in ``hands`` order
IK_SOLVER = "daqp"  # what mink's dependency list brings (qpsolvers + daqp)
# The controller's behaviour version: bump it whenever a change makes the same options act differently. A dataset
# build keys its IK experts on it (pianoverse.data.spec), so a changed controller rebuilds rather than resumes.
IK_VERSION = "3"

# Tuned constants (on the train songs and held-out segments, never on the songs results are reported on).
# Lengths in m, heights above the key tops of the scene at rest.
PRESS_DEPTH = 0.004  # below the fully pressed key surface at the press point (a key is down near its stop)
HOVER_HEIGHT = 0.012  # above the black key tops: what a finger moving to its next key must clear
# Above the white key tops, over a white key's press point where that point lies in front of the black keys (a
# finger moving between white keys there clears no black key).
WHITE_HOVER_HEIGHT = 0.012
IDLE_HEIGHT = 0.02  # above the black key tops, for fingers without a note
WHITE_TOLERANCE = 0.007  # press a white key only once the fingertip is this close to it across the keyboard
BLACK_TOLERANCE = 0.004  # the same for a black key (10 mm wide)
# From the white key's centre towards its front (+x): in front of the black keys (their fronts are 15 mm ahead of
# the white keys' centres), where a finger moves between white keys without clearing black ones.
WHITE_PRESS_X = 0.035
BLACK_PRESS_X = 0.02  # from the black key's centre towards its front (its front third)
TIP_COST = 3.0  # fingertip position task weight (y and z)
ALONG_KEY_COST = 0.1  # weight of x (along the key), times TIP_COST: any point of the key top presses it
IDLE_COST = 0.5  # z-only weight of the fingers without a note (they must not press)
POSTURE_COST = 0.005  # pull towards the ready pose
SLIDE_COST = 0.3  # pull of each forearm slide towards where it is (an idle hand stays put)
COUPLING_COST = 0.1  # J1 = J2 for the tendon-driven fingers
DAMPING = 1e-3  # Levenberg-Marquardt damping of the QP
ITERATIONS = 3  # QP steps per control step (warm-started from the last step's solution)
READY_HEIGHT = 0.02  # above the white keys: the fingertips of the ready pose (posture target)
READY_X = 0.0  # world x of the ready pose's fingertips (0 = the white keys' centre)
THUMB_AHEAD = 0.03  # the thumb sits this much nearer the front than the fingers
SERVO_GAIN = 1.5  # command q + gain * (q_ik - q) for the hand joints: > 1 leads the servo
# The forearm slides are overdamped servos (kp 300, damping 67.5: tau = 0.225 s, 20% of a step's gap per
# 50 ms step); 1 / (1 - exp(-0.05 / 0.225)) = 5 would close the gap in one step.
SLIDE_GAIN = 4.0
LIFT_RADIUS = 0.01  # with lift_wrong: how close across a key held down a free fingertip is lifted


@dataclass(frozen=True)
class IKConfig:
    """The controller's options: ``--ik-options``, a card's ``specialists: {ik: ...}``, a residual's
    ``prior_options``. Everything else is a tuned constant of this module or of :mod:`~pianoverse.control.schedule`;
    :data:`EXPERIMENTAL` lists the options kept for experiments."""

    # Send a finger down this many control steps before its note's first goal row: the position servos lag, and
    # one step puts the key-down near the score's onset.
    press_lead: int = 1
    # Lift the free fingertip within LIFT_RADIUS across of a key held down that the goal holds up (to
    # IDLE_HEIGHT, z weight TIP_COST): a finger pressed into a key it should not hold anchors its hand by friction.
    lift_wrong: bool = False

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any] | None) -> IKConfig:
        return known_options(cls, data, "IK")


# Options kept for experiments, off by default.
EXPERIMENTAL = {
    "lift_wrong": "lifts the IK's own F1, but experts with it gave a worse student in the demo's pipeline",
}


def options_from_json(text: str) -> dict[str, Any]:
    """The IKConfig fields a JSON object names (``--ik-options``), as given and checked; ValueError saying why not."""
    data = json_options(text, "IK", "IKConfig")
    IKConfig.from_dict(data)
    return data


class _CouplingTask(mink.Task):
    """J1 - J2 = 0 for each tendon-driven finger: the tendon actuator sets only their sum."""

    def __init__(self, nv: int, pairs: tuple[tuple[int, int], ...], cost: float) -> None:
        super().__init__(cost=np.full(len(pairs), cost), gain=1.0)
        self._jac = np.zeros((len(pairs), nv))
        for i, (a, b) in enumerate(pairs):
            self._jac[i, a], self._jac[i, b] = 1.0, -1.0
        self.k = len(pairs)

    def compute_error(self, configuration: mink.Configuration) -> np.ndarray:
        return self._jac @ configuration.q

    def compute_jacobian(self, configuration: mink.Configuration) -> np.ndarray:
        return self._jac


class _PointTask(mink.Task):
    """A site's world position, with a weight per *world* axis.

    mink's ``FrameTask`` works on the SE(3) body twist: its position weights act along the fingertip's own
    axes, and with no orientation target the log map still mixes the rotation error into the translation. A
    key is a world-aligned box, so the controller needs world axes (a z-only task for a hovering finger, a light
    x along the key): error ``p - p_target`` and Jacobian ``jacp`` from ``mj_jacSite``.
    """

    def __init__(self, model, site_id: int) -> None:
        super().__init__(cost=np.zeros(3), gain=1.0)
        self.k = 3
        self.site_id = site_id
        self.target = np.zeros(3)
        self._jacp = np.zeros((3, model.nv))

    def compute_error(self, configuration: mink.Configuration) -> np.ndarray:
        return configuration.data.site_xpos[self.site_id] - self.target

    def compute_jacobian(self, configuration: mink.Configuration) -> np.ndarray:
        mujoco.mj_jacSite(configuration.model, configuration.data, self._jacp, None, self.site_id)
        return self._jacp


class _HandIK:
    """mink tasks and limits for one hand (its 5 fingertips, posture, coupling)."""

    def __init__(self, hand: HandModel) -> None:
        self.hand = hand
        model = hand.model
        self.configuration = mink.Configuration(model)
        self.tips = [_PointTask(model, int(site)) for site in hand.tip_sites]
        self.posture = mink.PostureTask(model, cost=POSTURE_COST)
        posture_cost = np.full(model.nv, POSTURE_COST)
        posture_cost[list(hand.slide_qpos)] = SLIDE_COST
        self.posture_cost = posture_cost
        self.posture.set_cost(posture_cost)
        self.slides = list(hand.slide_qpos)
        self.neutral = np.clip(np.zeros(model.nq), model.jnt_range[:, 0], model.jnt_range[:, 1])
        self.posture.set_target(self.neutral)
        self.coupling = _CouplingTask(model.nv, hand.coupled, COUPLING_COST)
        self.limits = [mink.ConfigurationLimit(model)]
        self.gains = np.full(model.nq, SERVO_GAIN)
        self.gains[list(hand.slide_qpos)] = SLIDE_GAIN
        self.warm: np.ndarray | None = None
        self.ready = self.neutral

    def fingertips(self, q: np.ndarray) -> np.ndarray:
        self.configuration.update(q)
        return np.array(self.configuration.data.site_xpos[self.hand.tip_sites])

    def solve(
        self,
        q: np.ndarray,
        targets: np.ndarray,
        costs: np.ndarray,
        iterations: int | None = None,
        slides: tuple[np.ndarray, np.ndarray] | None = None,
        posture_cost: np.ndarray | None = None,
    ) -> np.ndarray:
        """Joint targets that bring the 5 fingertips to ``targets`` (5, 3), per-axis weights ``costs`` (5, 3).

        The QP starts from the last solution when there is one (warm start: the solution converges over the
        control steps instead of restarting from the lagging measured pose each step), else from ``q``.
        ``slides``: (positions, posture costs) of the two forearm slides, for a caller that plans where the hand
        goes (the plan expert); by default they are pulled to where they are, at SLIDE_COST. ``posture_cost``: the
        posture weight of every joint (the slides' from ``slides``), by default POSTURE_COST.
        """
        for task, target, cost in zip(self.tips, targets, costs, strict=True):
            task.cost = np.asarray(cost, dtype=np.float64)
            task.target = np.asarray(target, dtype=np.float64)
        tasks = [*self.tips, self.posture, self.coupling]
        target = np.array(self.ready, copy=True)
        target[self.slides] = q[self.slides]  # the slides stay put unless a fingertip task moves them
        if slides is not None:
            target[self.slides] = slides[0]
            weights = np.full(len(q), POSTURE_COST) if posture_cost is None else np.array(posture_cost)
            weights[self.slides] = slides[1]
            self.posture.set_cost(weights)
        self.posture.set_target(target)
        self.configuration.update(q if self.warm is None else self.warm)
        for _ in range(ITERATIONS if iterations is None else iterations):
            v = mink.solve_ik(self.configuration, tasks, 1.0, IK_SOLVER, damping=DAMPING, limits=self.limits)
            self.configuration.integrate_inplace(v, 1.0)
        if slides is not None:
            self.posture.set_cost(self.posture_cost)
        self.warm = np.array(self.configuration.q)
        return self.warm

    def set_ready_pose(self, tips: np.ndarray) -> None:
        """Solve for the pose with the 5 fingertips at ``tips`` (5, 3) and make it the posture target.

        The Shadow hand's zero pose holds the fingers straight 10 cm above the keys; a finger can only reach a
        key from there by curling far, dragging its neighbours down with it. From a ready pose (wrist and
        fingers curled, tips just above the keys) a press is a small motion of one finger.
        """
        saved = self.posture.cost.copy()
        self.posture.set_cost(np.zeros_like(saved))
        self.warm = None
        q = self.solve(self.neutral, tips, np.ones((5, 3)), iterations=60)
        self.posture.set_cost(saved)
        self.ready = q
        self.warm = None


class IKController:
    """Deterministic OT-guided IK controller for the 39-d piano action (see the module docstring)."""

    name = "ik"

    def __init__(self, env_options: Any = None, config: IKConfig | dict[str, Any] | None = None, task=None):
        """``env_options``: EnvOptions / dict of the env the actions are for; ``task``: its PianoverseTask, if
        one exists already (else a scene with those options is built)."""
        from pianoverse.env.options import EnvOptions

        if isinstance(env_options, dict) or env_options is None:
            env_options = EnvOptions.from_dict(dict(env_options or {}))
        if not env_options.reduced_action_space or env_options.n_steps_lookahead < 1:
            raise InputError("the IK controller needs the reduced 39-d action and a goal look-ahead >= 1")
        self.env_options = env_options
        self.config = config if isinstance(config, IKConfig) else IKConfig.from_dict(config)
        if task is None:
            task = _scene_task(env_options)
        from dm_control import mjcf

        # the scene at rest, compiled once for the key geometry and the ready poses
        physics = mjcf.Physics.from_mjcf_model(task.root_entity.mjcf_model)
        self.keys: KeyGeometry = key_geometry(physics, task.piano)
        self.hands = [_HandIK(hand_model(h)) for h in (task.right_hand, task.left_hand)]
        self._press_points, self._hover_points = self._key_points()
        self._idle_z = float(np.max(self.keys.top)) + IDLE_HEIGHT  # fingers without a note
        self._thumb_press, self._thumb_hover = self._key_points(THUMB_AHEAD)
        self._set_ready_poses(task, physics)
        self._rows = env_options.n_steps_lookahead + 1
        self.schedule = Schedule(black=self.keys.is_black)
        self._t = 0
        self._last_goal: np.ndarray | None = None
        self._pressing = [None] * layout.N_FINGERTIPS
        self._solution: list[tuple[np.ndarray, np.ndarray]] = []

    @classmethod
    def from_env(cls, env: Any, config: IKConfig | dict[str, Any] | None = None) -> IKController:
        """The controller for a built ``pianoverse/Piano-v0`` env (reuses its task's entities)."""
        base = getattr(env, "unwrapped", env)
        return cls(base.options, config, task=base.piano_task)

    # Geometry.

    def _key_points(self, ahead: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
        """(88, 3) press points (front part of each key, pressed to full travel + depth) and hover points.

        ``ahead`` moves the point towards the front of the key (the thumb reaches less far back than the
        fingers), never past 5 mm from the key's front edge. A white key's hover point is low (WHITE_HOVER_HEIGHT)
        only where it lies in front of the black keys.
        """
        k = self.keys
        x = k.centre[:, 0] + np.where(k.is_black, BLACK_PRESS_X, WHITE_PRESS_X) + ahead
        x = np.minimum(x, k.centre[:, 0] + k.half_size[:, 0] - 0.005)
        drop = (x - k.hinge_x) * np.tan(k.max_angle)  # key surface travel at x when fully pressed
        press = np.stack([x, k.centre[:, 1], k.top - drop - PRESS_DEPTH], axis=1)
        hover_z = np.full(len(x), float(np.max(k.top)) + HOVER_HEIGHT)
        black_front = float(np.max((k.centre[:, 0] + k.half_size[:, 0])[k.is_black]))
        low = ~k.is_black & (x > black_front + 0.005)
        hover_z[low] = float(np.max(k.top[~k.is_black])) + WHITE_HOVER_HEIGHT
        hover = np.stack([x, k.centre[:, 1], hover_z], axis=1)
        return press, hover

    def _set_ready_poses(self, task, physics) -> None:
        """Each hand's posture target: its fingertips, as at rest in y, READY_HEIGHT above the white keys."""
        sites = list(task.right_hand.fingertip_sites) + list(task.left_hand.fingertip_sites)
        rest = np.array(physics.bind(sites).xpos).reshape(2, FINGERS_PER_HAND, 3)
        z = float(np.max(self.keys.top[~self.keys.is_black])) + READY_HEIGHT
        for hand, tips in zip(self.hands, rest, strict=True):
            ready = tips.copy()
            ready[:, 0] = READY_X
            ready[0, 0] += THUMB_AHEAD
            ready[:, 2] = z
            hand.set_ready_pose(ready)

    # Policy API (eval.policy.PolicyAdapter).

    def reset(self, seed: int | None = None) -> None:
        """New episode: forget the plan (the controller has no randomness; ``seed`` is accepted for the API)."""
        del seed
        self.schedule.reset()
        self._pressing: list[tuple[int, int] | None] = [None] * layout.N_FINGERTIPS
        for hand in self.hands:
            hand.warm = None
        self._t = 0
        self._last_goal = None

    def act(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        agent = np.asarray(obs[layout.AGENT_POS.key], dtype=np.float64)
        env_state = np.asarray(obs[layout.ENVIRONMENT_STATE.key], dtype=np.float64)
        goal = env_state[: self._rows * layout.GOAL_ROW_SIZE].reshape(self._rows, layout.GOAL_ROW_SIZE)
        if self._last_goal is not None and not np.array_equal(goal[:-1], self._last_goal[1:]):
            self.reset()  # not the next step of the episode we were playing: plan afresh
        elif self._last_goal is not None:
            self._t += 1
        self._last_goal = goal
        keys = goal[:, : layout.N_KEYS] > 0.5
        tips = agent[layout.AGENT_POS["fingertip_positions"].slice].reshape(layout.N_FINGERTIPS, 3)
        self.schedule.update(keys, self._t, tips, self._press_points)
        targets, costs = self._targets(tips)
        if self.config.lift_wrong:
            state = env_state[layout.ENVIRONMENT_STATE["piano_state"].slice]
            self._lift_wrong(np.flatnonzero((state > 0.5) & ~keys[0]), tips, targets, costs)
        action = np.zeros(layout.ACTION_DIM)
        self._solution = []
        for h, (hand, block) in enumerate(zip(self.hands, HAND_BLOCKS, strict=True)):
            q = hand.hand.joints_from_obs(agent[layout.AGENT_POS[block].slice])
            fk = hand.fingertips(q)
            offset = np.mean(tips[h * FINGERS_PER_HAND : (h + 1) * FINGERS_PER_HAND] - fk, axis=0)
            sl = slice(h * FINGERS_PER_HAND, (h + 1) * FINGERS_PER_HAND)
            q_ik = hand.solve(q, targets[sl] - offset, costs[sl])
            self._solution.append((q_ik, offset))
            q_cmd = q + hand.gains * (q_ik - q)
            n = hand.hand.model.nu
            action[h * n : (h + 1) * n] = hand.hand.normalised_action(q_cmd)
        action[-1] = 1.0 if goal[0, -1] > 0.5 else -1.0
        return action.astype(np.float32)

    @property
    def press_points(self) -> np.ndarray:
        """(88, 3) where a finger presses each key: the key's front part, at full travel + PRESS_DEPTH."""
        return self._press_points

    @property
    def idle_z(self) -> float:
        """Height of a fingertip without a note (IDLE_HEIGHT above the black key tops)."""
        return self._idle_z

    def key_points(self, thumb: bool, press: bool) -> np.ndarray:
        """(88, 3) where a finger (the thumb: nearer the front) presses each key, or hovers over it."""
        if thumb:
            return self._thumb_press if press else self._thumb_hover
        return self._press_points if press else self._hover_points

    @property
    def press_tolerance(self) -> np.ndarray:
        """(88,) m: how close across its key a fingertip must be before it is sent down (white / black key)."""
        return np.where(self.keys.is_black, BLACK_TOLERANCE, WHITE_TOLERANCE)

    def finger_plan(self) -> list[tuple[int | None, bool]]:
        """Per fingertip, after :meth:`act`: the key it plays at this step (None: no note) and whether it was sent
        down to press it (it is over the key and the note is due). For diagnostics (``experiments/ik_misses/ik_misses.py``)."""
        plan = []
        for f, pressing in enumerate(self._pressing):
            note = self.schedule.current(f, self._t)
            plan.append((None if note is None else note.key, pressing is not None))
        return plan

    def solution(self) -> list[np.ndarray]:
        """Per hand, after :meth:`act`: the joint positions the IK solved for this step (the hand model's qpos)."""
        return [q for q, _ in self._solution]

    def solved_fingertips(self) -> np.ndarray:
        """(10, 3) after :meth:`act`: where the solved pose puts the fingertips, in the observation's frame.

        Against the measured fingertips this tells a plan the hands reach late (the solution is over the key, the
        hand is not: servo lag) from one they cannot reach (the solution is off the key too). For diagnostics.
        """
        return np.concatenate(
            [h.fingertips(q) + off for h, (q, off) in zip(self.hands, self._solution, strict=True)]
        )

    def _lift_wrong(
        self, wrong: np.ndarray, tips: np.ndarray, targets: np.ndarray, costs: np.ndarray
    ) -> None:
        """Lift the fingertip nearest to each key held down that the goal holds up (it anchors its hand)."""
        free = np.array([p is None for p in self._pressing])
        for k in wrong:
            gap = np.abs(tips[:, 1] - self._press_points[k, 1])
            gap[~free] = np.inf
            f = int(np.argmin(gap))
            if gap[f] < LIFT_RADIUS:
                targets[f, 2] = max(targets[f, 2], self._idle_z)
                costs[f, 2] = max(costs[f, 2], TIP_COST)

    def _targets(self, tips: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(10, 3) fingertip targets and (10, 3) per-axis task weights for this step, from the fingertips (10, 3).

        A finger due to press goes down only once it is over its key (within the key's tolerance across it):
        a finger that lands on the neighbouring key sticks there by friction and drags its hand.
        """
        c, t = self.config, self._t
        targets = np.zeros((layout.N_FINGERTIPS, 3))
        costs = np.zeros((layout.N_FINGERTIPS, 3))
        tolerance = self.press_tolerance
        for f in range(layout.N_FINGERTIPS):
            note = self.schedule.current(f, t)
            if note is None:
                self._pressing[f] = None
                targets[f] = (0.0, 0.0, self._idle_z)
                costs[f] = (0.0, 0.0, IDLE_COST)
                continue
            press_from = note.start - c.press_lead
            prev_end = self.schedule.previous_end(f, note)
            if prev_end is not None:
                press_from = max(press_from, prev_end + MIN_LIFT_STEPS)
            release_at = self.schedule.release_of(f, note)
            pressing = t >= press_from and (release_at is None or t < release_at)
            was_pressing = self._pressing[f] == note.ident
            tol = self.keys.half_size[note.key, 1] if was_pressing else tolerance[note.key]
            front = self.keys.centre[note.key, 0] + self.keys.half_size[note.key, 0]
            pressing &= abs(tips[f, 1] - self._press_points[note.key, 1]) < tol and tips[f, 0] < front
            self._pressing[f] = note.ident if pressing else None
            thumb = f % FINGERS_PER_HAND == 0
            if thumb:
                point = self._thumb_press if pressing else self._thumb_hover
            else:
                point = self._press_points if pressing else self._hover_points
            targets[f] = point[note.key]
            costs[f] = (ALONG_KEY_COST * TIP_COST, TIP_COST, TIP_COST)
        return targets, costs


def _scene_task(env_options: Any):
    """A PianoverseTask with these options (the scene only: its song does not matter to the kinematics)."""
    from pianoverse.env import songs
    from pianoverse.env.task import PianoverseTask

    midi = songs.resolve("robopianist/CMajorScaleTwoHands").midi
    return PianoverseTask(midi, env_options)


__all__ = ["IKConfig", "IKController"]
