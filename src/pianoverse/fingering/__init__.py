"""Fingering without human labels: per-step optimal-transport assignment of keys to fingertips (RP1M)."""

from pianoverse.fingering.ot import Assignment, assign, assign_cost, key_target_points, ot_reward

__all__ = ["Assignment", "assign", "assign_cost", "key_target_points", "ot_reward"]
