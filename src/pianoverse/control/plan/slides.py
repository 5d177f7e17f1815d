"""The forearm slides as the linear plant they are, so the plan can command them ahead of time.

Each forearm slide is a MuJoCo position servo on a prismatic joint: ``m x'' = kp (u - x) - d x'``, with ``m`` the
hand's inertia along the slide, ``kp`` the actuator gain and ``d`` the joint damping (robopianist makes it critical,
so the time constant ``2 m / d`` is what the IK calls the slides' lag). Between control steps the command is held,
so the plant is an exact two-state discrete system ``s' = A s + B u`` (state: position, velocity). Knowing it, the
plan does two things the reactive IK cannot:

* **feed-forward**: the command sequence whose response follows a planned path (:meth:`SlideModel.feedforward`, a
  regularised least-squares inverse of the plant over the whole song), so the hand starts moving before its notes
  and arrives on time instead of 0.2 s late;
* **feedback**: a state correction that removes a deviation from the planned response in two steps
  (:meth:`SlideModel.correction`), so a start away from the plan (random hand offsets, a student's state) or a
  push by a key still converges to the path.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np
from scipy.linalg import expm, solve_banded

SMOOTH_COMMAND = (
    1e-3  # weight of the command's step-to-step change in the feed-forward fit (per m of path error)
)


@dataclass(frozen=True)
class SlideModel:
    """One slide's discrete plant over a control step of ``dt`` s."""

    A: np.ndarray  # (2, 2)
    B: np.ndarray  # (2,)
    dt: float

    @classmethod
    def from_model(cls, model: mujoco.MjModel, qpos: np.ndarray, dof: int, dt: float) -> SlideModel:
        """The plant of the slide joint at ``dof`` (a hand model at pose ``qpos``): inertia, gain, damping."""
        data = mujoco.MjData(model)
        data.qpos[:] = qpos
        mujoco.mj_forward(model, data)
        mass = np.zeros((model.nv, model.nv))
        mujoco.mj_fullM(model, data, mass)
        joint = model.dof_jntid[dof]
        act = [
            i
            for i in range(model.nu)
            if model.actuator_trntype[i] == mujoco.mjtTrn.mjTRN_JOINT and model.actuator_trnid[i, 0] == joint
        ]
        kp = float(model.actuator_gainprm[act[0], 0])
        return cls.from_physics(float(mass[dof, dof]), kp, float(model.dof_damping[dof]), dt)

    @classmethod
    def from_physics(cls, mass: float, kp: float, damping: float, dt: float) -> SlideModel:
        cont = np.array([[0.0, 1.0], [-kp / mass, -damping / mass]])
        inp = np.array([0.0, kp / mass])
        aug = np.zeros((3, 3))
        aug[:2, :2], aug[:2, 2] = cont * dt, inp * dt
        ex = expm(aug)
        return cls(A=ex[:2, :2], B=ex[:2, 2], dt=dt)

    def simulate(self, u: np.ndarray, x0: float, v0: float = 0.0) -> np.ndarray:
        """(T + 1, 2) states under the commands ``u`` (T,), from (x0, v0)."""
        s = np.zeros((len(u) + 1, 2))
        s[0] = (x0, v0)
        for t, ut in enumerate(u):
            s[t + 1] = self.A @ s[t] + self.B * ut
        return s

    def impulse(self, n: int) -> np.ndarray:
        """(n,) position response at steps 1..n to a command of 1 held for step 0 only, from rest."""
        h = np.zeros(n)
        s = self.B.copy()
        for k in range(n):
            h[k] = s[0]
            s = self.A @ s
        return h

    def feedforward(self, path: np.ndarray, x0: float, v0: float = 0.0) -> np.ndarray:
        """(T,) commands whose response follows ``path`` (T,: the positions wanted after steps 0..T-1).

        Least squares with a small penalty on the command's change: the plant's lag makes the exact inverse
        ring; the penalty keeps the commands smooth. The path itself should already be smooth (see
        :func:`pianoverse.control.plan.reference.slide_path`).
        """
        n = len(path)
        if n == 0:
            return np.zeros(0)
        h = self.impulse(n)
        gamma = np.zeros((n, n))
        for k in range(n):
            gamma[k:, k] = h[: n - k]
        free = self.simulate(np.full(n, x0), x0, v0)[1:, 0]
        # min |gamma u - (path - free)|^2 + w |D (u - x0)|^2; the unknown is u - x0 so the hold is the origin
        diff = np.diff(np.eye(n), axis=0)
        lhs = gamma.T @ gamma + SMOOTH_COMMAND * diff.T @ diff
        rhs = gamma.T @ (np.asarray(path, dtype=np.float64) - free)
        return x0 + np.linalg.solve(lhs, rhs)

    def correction(self, error: np.ndarray) -> float:
        """The command change that cancels a state ``error`` (planned - measured, (2,)) in position in 2 steps."""
        a2 = self.A @ self.A
        b2 = (self.A @ self.B + self.B)[0]
        return float((a2 @ np.asarray(error))[0] / b2)


def smooth_path(centre: np.ndarray, weight: np.ndarray, stiffness: float) -> np.ndarray:
    """The path closest to ``centre`` where ``weight`` > 0, with ``stiffness`` on its second difference.

    ``min sum w (x - c)^2 + stiffness * sum (x[t+1] - 2 x[t] + x[t-1])^2``: a smoothing spline on the step grid;
    where the weight is 0 the path is free, so it moves between its constraints early and smoothly.
    """
    n = len(centre)
    if n < 3:
        return np.array(centre, dtype=np.float64)
    w = np.asarray(weight, dtype=np.float64) + 1e-9
    d2 = np.zeros((n - 2, n))
    idx = np.arange(n - 2)
    d2[idx, idx], d2[idx, idx + 1], d2[idx, idx + 2] = 1.0, -2.0, 1.0
    lhs = np.diag(w) + stiffness * d2.T @ d2
    ab = np.zeros((5, n))  # pentadiagonal: solve it banded
    for k in range(-2, 3):
        ab[2 - k, max(k, 0) : n + min(k, 0)] = np.diagonal(lhs, k)
    return solve_banded((2, 2), ab, w * np.asarray(centre, dtype=np.float64))
