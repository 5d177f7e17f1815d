"""The one definition of the 1144-d RP1M observation and the 39-d action.

Env, datasets and policies all import this module, so a slice means the same thing everywhere.
The full observation vector is ``concat(agent_pos, environment_state)``:

* ``agent_pos`` (LeRobot ``observation.state``, 76-d): what the robot knows about itself.
* ``environment_state`` (LeRobot ``observation.environment_state``, 1068-d): the score and the piano.
"""

from __future__ import annotations

from dataclasses import dataclass

# RP1M constants [RP1M-paper App. B.2, Table 3]; see docs/references.md §1.3 / §2.2.
N_KEYS = 88
N_STEPS_LOOKAHEAD = 10  # RP1M / robopianist-rl look-ahead; the goal holds the current step + 10
GOAL_ROWS = N_STEPS_LOOKAHEAD + 1
GOAL_ROW_SIZE = N_KEYS + 1  # 88 keys + sustain, robopianist's native row layout
N_FINGERTIPS = 10  # right thumb..little, then left thumb..little (robopianist's fingering index order)
HAND_JOINTS_PER_HAND = (
    23  # 24 Shadow joints - THJ5, THJ1, LFJ5 (reduced space) = 21 hinges, + 2 forearm slides
)
ACTION_DIM = 39  # 2 x (17 hand actuators + 2 forearm slides) + sustain (reduced action space)
CONTROL_HZ = 20


@dataclass(frozen=True)
class Slice:
    """A named, contiguous block of a flat vector."""

    name: str
    start: int
    size: int
    meaning: str

    @property
    def stop(self) -> int:
        return self.start + self.size

    @property
    def slice(self) -> slice:
        return slice(self.start, self.stop)


@dataclass(frozen=True)
class Block:
    """A flat vector made of consecutive slices (one LeRobot feature)."""

    key: str  # gymnasium observation key
    lerobot_key: str  # LeRobot feature name
    slices: tuple[Slice, ...]

    @property
    def size(self) -> int:
        return sum(s.size for s in self.slices)

    def __getitem__(self, name: str) -> Slice:
        for s in self.slices:
            if s.name == name:
                return s
        raise KeyError(f"{self.key} has no slice {name!r}; it has {[s.name for s in self.slices]}")

    def names(self) -> list[str]:
        """One name per dimension, for LeRobot's ``features[...]['names']``."""
        out: list[str] = []
        for s in self.slices:
            out.extend(_dim_names(s))
        return out


def _blocks(key: str, lerobot_key: str, parts: list[tuple[str, int, str]]) -> Block:
    slices, start = [], 0
    for name, size, meaning in parts:
        slices.append(Slice(name, start, size, meaning))
        start += size
    return Block(key, lerobot_key, tuple(slices))


AGENT_POS = _blocks(
    "agent_pos",
    "observation.state",
    [
        (
            "fingertip_positions",
            3 * N_FINGERTIPS,
            "world xyz (m) of the 10 fingertips, right thumb..little then left",
        ),
        ("rh_joints", HAND_JOINTS_PER_HAND, "right hand joint positions (rad) + forearm tx, ty (m)"),
        ("lh_joints", HAND_JOINTS_PER_HAND, "left hand joint positions (rad) + forearm tx, ty (m)"),
    ],
)

ENVIRONMENT_STATE = _blocks(
    "environment_state",
    "observation.environment_state",
    [
        (
            "goal",
            GOAL_ROWS * GOAL_ROW_SIZE,
            "11 look-ahead rows x (88 keys to press + sustain), binary, row 0 = now",
        ),
        ("piano_state", N_KEYS, "key joint positions, normalised to [0, 1] (1 = fully pressed)"),
        ("sustain_state", 1, "sustain pedal state in [0, 1]"),
    ],
)

OBSERVATION_DIM = AGENT_POS.size + ENVIRONMENT_STATE.size
assert OBSERVATION_DIM == 1144, OBSERVATION_DIM


def _dim_names(s: Slice) -> list[str]:
    if s.name == "fingertip_positions":
        fingers = ["thumb", "index", "middle", "ring", "little"]
        return [f"{h}_{f}_{ax}" for h in ("rh", "lh") for f in fingers for ax in "xyz"]
    if s.name == "goal":
        return [
            f"goal_t{r}_{'sustain' if k == N_KEYS else f'key{k:02d}'}"
            for r in range(GOAL_ROWS)
            for k in range(GOAL_ROW_SIZE)
        ]
    if s.name == "piano_state":
        return [f"key{k:02d}_state" for k in range(N_KEYS)]
    return [f"{s.name}_{i}" for i in range(s.size)]


def table() -> list[dict[str, object]]:
    """The layout as rows (feature, slice, start, size, meaning), e.g. for the README or ``pianoverse env layout``."""
    rows = []
    for block in (AGENT_POS, ENVIRONMENT_STATE):
        for s in block.slices:
            rows.append(
                {
                    "feature": block.lerobot_key,
                    "name": s.name,
                    "start": s.start,
                    "size": s.size,
                    "meaning": s.meaning,
                }
            )
    return rows
