"""Controllers that play without learning: the OT-guided IK specialist (:mod:`pianoverse.control.ik`)."""

from pianoverse.control.ik import IKConfig, IKController

__all__ = ["IKConfig", "IKController"]
