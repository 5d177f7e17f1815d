"""Every knob of the piano env in one serialisable dataclass, with RP1M's values as defaults.

A recipe file, a CLI flag, a LeRobot ``EnvConfig`` field and a Hub JSON all set the same field, so the
dataclass is flat, typed and made of plain values only.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields
from typing import Any

import numpy as np

from pianoverse.env import layout

# RoboPianist timing [RP-code robopianist/suite/tasks/base.py]: 10 physics substeps per 20 Hz control step.
PHYSICS_TIMESTEP = 0.005
CONTROL_TIMESTEP = 1.0 / layout.CONTROL_HZ

# RP1M / OmniPianist episode = one 550-step (27.5 s) chunk [RP1M-paper §4.3].
RP1M_EPISODE_STEPS = 550
# RP1M DroQ slows every song by 25% [RP1M-paper App. B.2, Table 4].
RP1M_STRETCH = 1.25
# The reward weights of RP1M Eq. 3 [RP1M-paper App. B.1]: r = r_OT + r_press + r_sustain + a1 r_coll + a2 r_energy.
OT_WEIGHT = 1.0
COLLISION_WEIGHT = 0.5
ENERGY_WEIGHT = 5e-3
# pianoverse's own choice: an episode counts as a success when its per-step key F1 reaches this value. RP1M uses
# F1 > 0.75 as its bar for a good specialist (79% of RP1M agents pass it) [RP1M-paper §4.3].
SUCCESS_F1 = 0.75
# robopianist's randomize_hand_positions shifts both hands along the keyboard by U(-0.05, 0.05) m
# [RP-code robopianist/suite/tasks/piano_with_shadow_hands.py _POSITION_OFFSET].
HAND_OFFSET_RANGE = 0.05


def offset_grid(n: int, half_range: float = HAND_OFFSET_RANGE) -> list[float]:
    """``n`` hand offsets (m) evenly over [-half_range, half_range]; n = 1 is the trained start (0)."""
    if n < 1:
        raise ValueError(f"the offset grid needs at least 1 point, got {n}")
    return [0.0] if n == 1 else [round(float(x), 6) for x in np.linspace(-half_range, half_range, n)]


@dataclass
class EnvOptions:
    """Options of :class:`pianoverse.env.task.PianoverseTask` and the gymnasium env (RP1M defaults)."""

    # Task (robopianist PianoWithShadowHands / PianoTask arguments).
    n_steps_lookahead: int = layout.N_STEPS_LOOKAHEAD  # goal = (n+1) x 89
    reduced_action_space: bool = True  # 39-d action [RP1M-paper §3]
    gravity_compensation: bool = True
    primitive_fingertip_collisions: bool = True  # capsule fingertips: faster, as robopianist-rl run.sh
    trim_silence: bool = True
    stretch: float = RP1M_STRETCH  # tempo stretch (>1 = slower), robopianist MidiFile.stretch
    shift: int = 0  # transpose by semitones
    initial_buffer_time: float = 0.0  # seconds of silence added before the first note
    wrong_press_termination: bool = False
    randomize_hand_positions: bool = False
    # m along the keyboard, both hands, added to robopianist's random offset (which is uniform in +-HAND_OFFSET_RANGE):
    # a fixed start away from the trained one, for evaluating a specialist over a grid of offsets.
    hand_offset: float = 0.0
    disable_hand_collisions: bool = False
    change_color_on_activation: bool = True  # pressed keys turn green in renders
    control_timestep: float = CONTROL_TIMESTEP
    physics_timestep: float = PHYSICS_TIMESTEP
    # Reward.
    ot_weight: float = OT_WEIGHT
    collision_weight: float = COLLISION_WEIGHT
    energy_weight: float = ENERGY_WEIGHT
    # Episode: the song (segment) ends the episode; this caps it (gymnasium truncation).
    max_episode_steps: int = RP1M_EPISODE_STEPS
    success_f1: float = SUCCESS_F1
    # Rendering (MuJoCo offscreen, MUJOCO_GL=egl on a headless box).
    render_camera: str = "piano/back"
    render_height: int = 240
    render_width: int = 320

    def __post_init__(self) -> None:
        if self.n_steps_lookahead < 0:
            raise ValueError(f"n_steps_lookahead must be >= 0, got {self.n_steps_lookahead}")
        if self.stretch <= 0:
            raise ValueError(f"stretch must be positive, got {self.stretch}")
        if self.max_episode_steps <= 0:
            raise ValueError(f"max_episode_steps must be positive, got {self.max_episode_steps}")
        if self.initial_buffer_time < 0:
            raise ValueError(f"initial_buffer_time must be >= 0, got {self.initial_buffer_time}")
        if isinstance(self.hand_offset, bool) or not isinstance(self.hand_offset, int | float):
            raise ValueError(f"hand_offset must be a number (m), got {self.hand_offset!r}")
        if not math.isfinite(self.hand_offset):
            raise ValueError(f"hand_offset must be finite, got {self.hand_offset}")
        ratio = self.control_timestep / self.physics_timestep
        if abs(ratio - round(ratio)) > 1e-6:
            raise ValueError(
                f"control_timestep {self.control_timestep} must be a multiple of physics_timestep "
                f"{self.physics_timestep}"
            )

    @property
    def is_rp1m_layout(self) -> bool:
        """True when the observation has the 1144-d layout of :mod:`pianoverse.env.layout`."""
        return self.n_steps_lookahead == layout.N_STEPS_LOOKAHEAD and self.reduced_action_space

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> EnvOptions:
        """Build from a plain dict; unknown keys are an error that names them (typos in recipes)."""
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise ValueError(f"unknown env option(s) {unknown}; known options: {sorted(known)}")
        return cls(**data)
