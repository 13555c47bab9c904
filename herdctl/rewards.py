"""The reward functions of the paper, importable as ``herdctl.rewards``; they live in
:mod:`herdctl.env.rewards`, which also says how a drone's reward is formed from them."""

from herdctl.env.rewards import (
    TERM_NAMES,
    RewardModel,
    RewardTerms,
    centring,
    centroid_progress,
    drone_cattle_continuity,
    drone_cattle_spacing,
    drone_drone_attraction,
    drone_drone_collision,
    drone_drone_long_range,
    drone_drone_spacing,
    terminal_bonus,
)

__all__ = [
    "TERM_NAMES",
    "RewardModel",
    "RewardTerms",
    "centring",
    "centroid_progress",
    "drone_cattle_continuity",
    "drone_cattle_spacing",
    "drone_drone_attraction",
    "drone_drone_collision",
    "drone_drone_long_range",
    "drone_drone_spacing",
    "terminal_bonus",
]
