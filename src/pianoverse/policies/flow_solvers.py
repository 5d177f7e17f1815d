"""ODE solvers for flow-matching sampling: integrate da/dt = v(a, t) from t=0 (noise) to t=1 (actions).

``euler`` is the OmniPianist FMT sampler (one velocity evaluation per step). ``midpoint`` and ``heun`` are the
second-order Runge-Kutta rules (two evaluations per step): at the same number of evaluations they take half
as many, better-aimed steps, which matters when the learned paths are curved.
``experiments/fmt_steps/fmt_steps.py`` measures F1 against latency for each.
"""

from __future__ import annotations

from collections.abc import Callable

from torch import Tensor

SOLVERS = ("euler", "midpoint", "heun")
EVALS_PER_STEP = {"euler": 1, "midpoint": 2, "heun": 2}

Velocity = Callable[[Tensor, float], Tensor]


def check_solver(solver: str, num_steps: int) -> None:
    if solver not in SOLVERS:
        raise ValueError(f"ode_solver must be one of {SOLVERS}, got {solver!r}")
    if num_steps < 1:
        raise ValueError(f"num_inference_steps must be >= 1, got {num_steps}")


def solver_times(solver: str, num_steps: int) -> list[float]:
    """Every flow time at which ``solver`` evaluates the velocity, in order of first use (no duplicates)."""
    check_solver(solver, num_steps)
    dt = 1.0 / num_steps
    times: list[float] = []
    for i in range(num_steps):
        t = i * dt
        times += {"euler": [t], "midpoint": [t, t + dt / 2], "heun": [t, t + dt]}[solver]
    return list(dict.fromkeys(times))


def integrate(velocity: Velocity, noise: Tensor, num_steps: int, solver: str = "euler") -> Tensor:
    """``num_steps`` steps of ``solver``; ``velocity(x, t)`` takes the flow time as a float (same for the batch).

    The evaluation times are exactly :func:`solver_times` (so a caller may precompute per-time tokens).
    """
    check_solver(solver, num_steps)
    x, dt = noise, 1.0 / num_steps
    for i in range(num_steps):
        t = i * dt
        k1 = velocity(x, t).to(x.dtype)
        if solver == "euler":
            x = x + dt * k1
        elif solver == "midpoint":
            x = x + dt * velocity(x + (dt / 2) * k1, t + dt / 2).to(x.dtype)
        else:  # heun: trapezoid of the slopes at both ends of the step
            k2 = velocity(x + dt * k1, t + dt).to(x.dtype)
            x = x + (dt / 2) * (k1 + k2)
    return x
