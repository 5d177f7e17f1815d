"""A song's plan as data: the score, the fingering, the slides' plants, and the corrections learned on the simulator.

:class:`SongPlan` is what a plan specialist saves and loads (:mod:`pianoverse.control.plan.store`). The step-by-step
reference (:class:`~.reference.Reference`) is derived from it: :meth:`SongPlan.rebuild` recomputes it after the
learning loop changes the corrections, so the corrections are the only thing learning writes.

The corrections are in task space, per note or per step (what iterative learning control updates, see
:mod:`~.learning`):

* ``lead`` / ``release``: steps a note is sent down earlier / let go of earlier than the reference's default;
* ``dy``: a lateral offset of the note's fingertip targets (m, world y), both hovering and pressing;
* ``dz``: a vertical offset of its press point (m; negative presses deeper);
* ``path``: an offset of each hand's planned slide path, per step (m).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from pianoverse.control.plan.fingering import Fingering
from pianoverse.control.plan.reference import N_FINGERS, PRESS_LEAD, Reference, build_reference
from pianoverse.control.plan.score import SongScore
from pianoverse.control.plan.slides import SlideModel


@dataclass
class Corrections:
    """Learned offsets of the reference (see the module docstring); zeros are the plan as computed."""

    lead: np.ndarray  # (n_notes,) int
    release: np.ndarray  # (n_notes,) int
    dy: np.ndarray  # (n_notes,) float
    dz: np.ndarray  # (n_notes,) float
    path: np.ndarray  # (T + 1, 2) float

    @classmethod
    def zeros(cls, n_notes: int, n_steps: int) -> Corrections:
        z = np.zeros(n_notes)
        return cls(z.astype(np.int64), z.astype(np.int64), z.copy(), z.copy(), np.zeros((n_steps + 1, 2)))

    def copy(self) -> Corrections:
        return Corrections(*(np.array(getattr(self, f)) for f in ("lead", "release", "dy", "dz", "path")))

    def arrays(self) -> dict[str, np.ndarray]:
        return {f: getattr(self, f) for f in ("lead", "release", "dy", "dz", "path")}


@dataclass
class SongPlan:
    """One song's plan (see the module docstring). ``slide_params``: (2, 2, 3) mass, gain, damping of each hand's
    (tx, ty) slide; ``start``: (2,) where each hand's tx slide is at the episode's first step."""

    song: str
    env_options: dict
    score: SongScore
    fingering: Fingering
    start: np.ndarray
    slide_params: np.ndarray
    corrections: Corrections
    reference: Reference = field(init=False, repr=False)

    def __post_init__(self) -> None:
        self.rebuild()

    @property
    def n_steps(self) -> int:
        return self.score.n_steps

    def models(self) -> list[SlideModel]:
        """Each hand's tx slide plant."""
        dt = float(self.env_options.get("control_timestep", 0.05))
        return [SlideModel.from_physics(*self.slide_params[h, 0], dt) for h in range(2)]

    def slide_models(self, ik=None) -> list[SlideModel]:
        del ik
        return self.models()

    def rebuild(self) -> None:
        """Derive the step-by-step reference from the fingering and the corrections."""
        c = self.corrections
        ref = build_reference(
            self.fingering, self.n_steps, self.start, self.models(), PRESS_LEAD, c.lead, c.release, c.path
        )
        self.reference = ref
        note = ref.note
        idle = note < 0
        self._dy = np.where(idle, 0.0, c.dy[np.maximum(note, 0)]) if len(c.dy) else np.zeros(note.shape)
        self._dz = np.where(idle, 0.0, c.dz[np.maximum(note, 0)]) if len(c.dz) else np.zeros(note.shape)

    def with_corrections(self, corrections: Corrections) -> SongPlan:
        return replace(self, corrections=corrections)

    def fingers_at(self, t: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(keys, press, dy, dz), each (10,), at step ``t``; past the song's end every finger idles."""
        if t < 0 or t >= self.n_steps:
            z = np.zeros(N_FINGERS)
            return np.full(N_FINGERS, -1), z.astype(bool), z, z
        r = self.reference
        return r.key[t], r.press[t], self._dy[t], self._dz[t]

    def slide_state(self, t: int, h: int) -> np.ndarray:
        """(position, velocity) of hand ``h``'s tx slide the plan expects when step ``t``'s observation is taken."""
        return self.reference.planned[min(max(t, 0), self.n_steps), h]

    def slide_command(self, t: int, h: int) -> float:
        """The feed-forward command of hand ``h``'s tx slide at step ``t``."""
        return float(self.reference.command[min(max(t, 0), self.n_steps - 1), h])
