"""A song's plan as data: the score, the fingering, the slides' plan, and the corrections learned on the simulator.

:class:`SongPlan` is what a plan specialist saves and loads (:mod:`pianoverse.control.plan.store`). The step-by-step
reference (:class:`~.reference.Reference`) is derived from it: :meth:`SongPlan.rebuild` recomputes it after the
learning loop changes the corrections, so the corrections are the only thing learning writes.

The corrections are in task space, per note or per step (what the learning loop updates, see :mod:`~.learning`),
and every per-step correction acts at its own step only, so a change from step ``t`` on leaves the episode before
``t`` exactly as it was (the search relies on it):

* ``lead`` / ``release`` (per note): steps a note is sent down earlier / let go of earlier than by default;
* ``dy`` (per step and finger): a lateral offset of the fingertip target (m, world y), hovering or pressing;
* ``dz`` (per step and finger): a vertical offset of the press point (m; negative presses deeper);
* ``du`` (per step and hand): an offset of the tx slide's command (m); the planned slide state follows it;
* ``force`` (per step and finger, 0 or 1): the finger is sent down on its note even when it is not yet within the
  IK's tolerance across its key (the tolerance guards against the neighbour key; where the search finds that the
  key is pressed anyway, it lifts the guard).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from pianoverse.control.plan.fingering import Fingering
from pianoverse.control.plan.reference import N_FINGERS, Reference, build_reference
from pianoverse.control.plan.score import SongScore
from pianoverse.control.plan.slides import SlideModel

CORRECTION_FIELDS = ("lead", "release", "dy", "dz", "du", "force")


@dataclass
class Corrections:
    """Learned offsets of the reference (see the module docstring); zeros are the plan as computed."""

    lead: np.ndarray  # (n_notes,) int
    release: np.ndarray  # (n_notes,) int
    dy: np.ndarray  # (T, 10)
    dz: np.ndarray  # (T, 10)
    du: np.ndarray  # (T, 2)
    force: np.ndarray  # (T, 10) int8

    @classmethod
    def zeros(cls, n_notes: int, n_steps: int) -> Corrections:
        z = np.zeros(n_notes, dtype=np.int64)
        per_finger = np.zeros((n_steps, N_FINGERS))
        return cls(
            z, z.copy(), per_finger, per_finger.copy(), np.zeros((n_steps, 2)), per_finger.astype(np.int8)
        )

    def copy(self) -> Corrections:
        return Corrections(*(np.array(getattr(self, f)) for f in CORRECTION_FIELDS))

    def arrays(self) -> dict[str, np.ndarray]:
        return {f: getattr(self, f) for f in CORRECTION_FIELDS}


@dataclass
class SongPlan:
    """One song's plan (see the module docstring).

    ``slide_params``: (2, 2, 3) mass, gain, damping of each hand's (tx, ty) slide; ``start``: (2,) where each hand's
    tx slide is at the episode's first step; ``path`` (T + 1, 2) / ``command`` (T, 2): the slides' planned path and
    its feed-forward commands (:func:`~.reference.slide_plan`).
    """

    song: str
    env_options: dict
    score: SongScore
    fingering: Fingering
    start: np.ndarray
    slide_params: np.ndarray
    path: np.ndarray
    command: np.ndarray
    corrections: Corrections
    reference: Reference = field(init=False, repr=False)

    def __post_init__(self) -> None:
        self.rebuild()

    @property
    def n_steps(self) -> int:
        return self.score.n_steps

    def slide_models(self) -> list[SlideModel]:
        """Each hand's tx slide plant."""
        dt = float(self.env_options.get("control_timestep", 0.05))
        return [SlideModel.from_physics(*self.slide_params[h, 0], dt) for h in range(2)]

    def rebuild(self) -> None:
        """Derive the step-by-step reference from the fingering, the slide plan and the corrections."""
        c = self.corrections
        self.reference = build_reference(
            self.fingering, self.n_steps, self.start, self.slide_models(), self.path, self.command,
            c.lead, c.release, c.du,
        )  # fmt: skip

    def with_corrections(self, corrections: Corrections) -> SongPlan:
        return replace(self, corrections=corrections)

    def fingers_at(self, t: int) -> tuple[np.ndarray, ...]:
        """(keys, press, dy, dz, force), each (10,), at step ``t``; past the song's end every finger idles."""
        if t < 0 or t >= self.n_steps:
            z = np.zeros(N_FINGERS)
            return np.full(N_FINGERS, -1), z.astype(bool), z, z, z.astype(bool)
        r, c = self.reference, self.corrections
        return r.key[t], r.press[t], c.dy[t], c.dz[t], c.force[t] > 0

    def slide_state(self, t: int, h: int) -> np.ndarray:
        """(position, velocity) of hand ``h``'s tx slide the plan expects when step ``t``'s observation is taken."""
        return self.reference.planned[min(max(t, 0), self.n_steps), h]

    def slide_command(self, t: int, h: int) -> float:
        """The (corrected) feed-forward command of hand ``h``'s tx slide at step ``t``."""
        return float(self.reference.command[min(max(t, 0), self.n_steps - 1), h])
