"""pianoverse: dexterous robotic piano playing at scale, on RoboPianist, LeRobot and MuJoCo."""

__version__ = "0.1.0"
