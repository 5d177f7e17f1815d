"""The accompanist: a person plays one part, the robot hands play the other in the MuJoCo env, in time.

:mod:`~pianoverse.accompany.schedule` turns the follower's tempo into goal rows, :mod:`~pianoverse.accompany.players`
plays them (a policy in the env, or the oracle), :mod:`~pianoverse.accompany.session` runs the loop and scores it,
:mod:`~pianoverse.accompany.run` builds everything from a score, a performance and a policy name (the CLI's entry).
"""
