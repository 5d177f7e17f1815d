"""pianoverse: dexterous robotic piano playing at scale, on RoboPianist, LeRobot and MuJoCo.

Importing the package registers the gymnasium env ``pianoverse/Piano-v0`` (a string entry point: mujoco,
robopianist and torch load only when an env is made).
"""

__version__ = "0.1.0"

from pianoverse.env.factory import register as _register_env  # noqa: E402

_register_env()
