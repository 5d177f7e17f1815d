"""The plan expert: a specialist computed for its song, not trained.

It reads the whole song in advance, plans the fingering and the hands' paths over all of it
(:mod:`~.fingering`, :mod:`~.reference`), commands the lagging forearm slides ahead of time (:mod:`~.slides`),
tracks that reference with the IK's QP (:mod:`~.tracker`), and learns corrections of the reference on the
deterministic simulator (:mod:`~.learning`).
"""
