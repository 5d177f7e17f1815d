"""A score as the follower sees it: notes in score seconds with a hand each, grouped into onsets (chords).

Score time is the score's own clock: seconds at its written tempo (a segment's or MIDI file's seconds, a
MusicXML file's quarters at its first tempo mark). The follower maps performance time onto it.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from pianoverse.music.notes import LEFT, RIGHT, Note

HANDS = {"rh": RIGHT, "lh": LEFT}
CHORD_TOLERANCE_S = 0.025  # score notes closer than this start together (one onset group)


@dataclass(frozen=True)
class Onset:
    """One onset group: the score time and the pitches struck there."""

    score_s: float
    pitches: frozenset[int]


@dataclass
class Score:
    """Notes (score seconds) with a hand per note; ``name`` says where it came from (for messages)."""

    name: str
    notes: list[Note]
    hands: list[str]
    _onsets: list[Onset] | None = field(default=None, repr=False)

    def __post_init__(self) -> None:
        if len(self.notes) != len(self.hands):
            raise ValueError(f"{self.name}: {len(self.notes)} notes but {len(self.hands)} hands")
        order = sorted(range(len(self.notes)), key=lambda i: (self.notes[i].onset_s, self.notes[i].pitch))
        self.notes = [self.notes[i] for i in order]
        self.hands = [self.hands[i] for i in order]

    def part(self, hand: str) -> Score:
        """The notes of one hand (``rh`` / ``lh`` or ``right`` / ``left``)."""
        h = HANDS.get(hand, hand)
        if h not in (LEFT, RIGHT):
            raise ValueError(f"hand must be rh or lh, got {hand!r}")
        keep = [i for i, x in enumerate(self.hands) if x == h]
        return Score(f"{self.name} [{h} hand]", [self.notes[i] for i in keep], [h] * len(keep))

    @property
    def onsets(self) -> list[Onset]:
        """Onset groups in time order (notes within :data:`CHORD_TOLERANCE_S` of a group's first note)."""
        if self._onsets is None:
            groups: list[tuple[float, set[int]]] = []
            for n in self.notes:
                if groups and n.onset_s - groups[-1][0] <= CHORD_TOLERANCE_S:
                    groups[-1][1].add(n.pitch)
                else:
                    groups.append((n.onset_s, {n.pitch}))
            self._onsets = [Onset(t, frozenset(p)) for t, p in groups]
        return self._onsets

    @property
    def onset_times(self) -> np.ndarray:
        return np.array([o.score_s for o in self.onsets], dtype=np.float64)

    @property
    def end_s(self) -> float:
        return max((n.offset_s for n in self.notes), default=0.0)
