"""Score following: performed note events in, the score position and the local tempo out (causal).

    from pianoverse.follow import load_score, load_performance, make_follower
    score = load_score("seg-c22d71743e2d")                  # or a .mid / .musicxml / .mxl file
    follower = make_follower("hmm", score.part("rh"))        # oltw | toltw | hmm
    for est in follower.follow(load_performance("perf.mid")):
        print(est.perf_s, est.score_s, est.tempo)

Free of the env: :mod:`~pianoverse.follow.io` (partitura / mido), :mod:`~pianoverse.follow.score`,
:mod:`~pianoverse.follow.followers` (parangonar's OLTW and T-OLTW, our HMM), :mod:`~pianoverse.follow.tempo`
(reactive / moving-average / linear), :mod:`~pianoverse.follow.synthetic` (performances with ground truth) and
:mod:`~pianoverse.follow.evaluate`.
"""

from pianoverse.follow.followers import METHODS, Estimate, Follower, make_follower
from pianoverse.follow.io import FollowInputError, NoteEvent, load_performance, load_score, port_events
from pianoverse.follow.score import Score
from pianoverse.follow.tempo import TEMPO_MODELS, TempoModel

__all__ = [
    "METHODS",
    "TEMPO_MODELS",
    "Estimate",
    "FollowInputError",
    "Follower",
    "NoteEvent",
    "Score",
    "TempoModel",
    "load_performance",
    "load_score",
    "make_follower",
    "port_events",
]
