"""LeRobot plugin for policy type ``fmt``: importing it registers ``FMTConfig`` (done by LeRobot's plugin scan)."""

from pianoverse.policies.fmt import FMTConfig, FMTPolicy, make_fmt_pre_post_processors

__all__ = ["FMTConfig", "FMTPolicy", "make_fmt_pre_post_processors"]
