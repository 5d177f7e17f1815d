"""The plan expert's options: ``pianoverse specialist plan`` flags, a card's ``specialists: {plan: ...}``, a recipe.

Every field has the tuned default; a plan saved with other options records them (``config.json``), and a dataset
build keys its plan experts on them (with :data:`PLAN_VERSION`), so a changed option plans afresh.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields
from typing import Any

from pianoverse.config import json_options, known_options
from pianoverse.errors import InputError

# The planner's behaviour version: bump it whenever a change makes the same options plan or act differently.
PLAN_VERSION = "1"


@dataclass(frozen=True)
class PlanConfig:
    """Options of the plan expert (tuned on the train songs and the development segments)."""

    # Learning-control iterations after the plan as computed (iteration 0); the best iteration is kept.
    iterations: int = 3
    # Tracker: the IK QP's pull of the tx slide to the planned position, and the gain of the QP's own slide change
    # added to the slide command.
    slide_pin: float = 30.0
    residual_gain: float = 4.0
    # Posture weight of the wrist's lateral joint and the fingers' abduction in the tracker's QP (0: the IK's).
    wrist_cost: float = 0.0
    # Share of the slides' two-step state correction applied each step (the feedback towards the plan).
    feedback: float = 0.5
    # Learning control, at step size 1: the share of a note's lateral error it moves the note's targets by, how
    # much deeper (m) a pressed-short note is sent, and the share of a hand's mean lateral error its slide command
    # moves by (:mod:`pianoverse.control.plan.learning`).
    lateral_gain: float = 1.0
    depth_step: float = 0.002
    slide_gain: float = 1.0
    # Command the slides with the plant's feed-forward of their planned path (off: the path itself, which the
    # slides follow with their lag; kept for the study's ablation).
    feedforward: bool = True

    def __post_init__(self) -> None:
        if isinstance(self.iterations, bool) or not isinstance(self.iterations, int) or self.iterations < 0:
            raise InputError(f"plan option iterations must be an integer >= 0, got {self.iterations!r}")
        if not isinstance(self.feedforward, bool):
            raise InputError(f"plan option feedforward must be true or false, got {self.feedforward!r}")
        for f in fields(self):
            v = getattr(self, f.name)
            if f.name in ("iterations", "feedforward"):
                continue
            if isinstance(v, bool) or not isinstance(v, int | float) or v < 0:
                raise InputError(f"plan option {f.name} must be a number >= 0, got {v!r}")

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any] | None) -> PlanConfig:
        return known_options(cls, data, "plan")

    @classmethod
    def from_json(cls, text: str) -> PlanConfig:
        """From ``--plan-options`` JSON; one-line errors."""
        return cls.from_dict(json_options(text, "plan", "PlanConfig"))
