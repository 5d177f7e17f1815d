"""Flow Matching Transformer, LeRobot policy type ``fmt``."""

from pianoverse.policies.fmt.configuration_fmt import FMTConfig
from pianoverse.policies.fmt.modeling_fmt import FMTPolicy
from pianoverse.policies.fmt.processor_fmt import make_fmt_pre_post_processors

__all__ = ["FMTConfig", "FMTPolicy", "make_fmt_pre_post_processors"]
