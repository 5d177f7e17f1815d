"""LeRobot env plugin shim: lerobot imports every installed dist named ``lerobot_env_*``; the code is
:mod:`pianoverse.env.lerobot_env` (``--env.type=pianoverse``)."""

from pianoverse.env.lerobot_env import PianoverseEnvConfig, make_one

__all__ = ["PianoverseEnvConfig", "make_one"]
