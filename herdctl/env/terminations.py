"""Episode ends, each by name (FACTS section 2): failures and success terminate, the time limit truncates.

A termination is a true end of the task (no value to bootstrap); the time limit is a truncation, so that
a learner bootstraps from the last state (SB3's ``TimeLimit.truncated``). All conditions are per world.
"""

from __future__ import annotations

import numpy as np

from herdctl.env.config import TerminationConfig

# Failures, in the order a reason is reported when several fire in one step.
FAILURES: tuple[str, ...] = ("collision", "isolation", "centroid_distance", "altitude")
# Every termination: the failures, then success.
TERMINATIONS: tuple[str, ...] = (*FAILURES, "success")
# Truncations.
TRUNCATIONS: tuple[str, ...] = ("time_limit",)
# Every way an episode ends, in reporting order.
ENDINGS: tuple[str, ...] = (*TERMINATIONS, *TRUNCATIONS)


def failure_conditions(
    nearest_distance: np.ndarray,
    drone_mask: np.ndarray,
    centroid_distance: np.ndarray,
    altitude: np.ndarray,
    target_altitude: float,
    config: TerminationConfig,
) -> dict[str, np.ndarray]:
    """Each failure condition of every world, ``name -> (W,)`` bool.

    - ``collision``: two active drones closer than ``collision_distance`` (paper: 0.2 m).
    - ``isolation``: an active drone farther than ``isolation_distance`` from every other (paper: 8 m).
    - ``centroid_distance``: the drones' centroid farther than ``centroid_distance`` from the herd's (15 m).
    - ``altitude``: an active drone off its target altitude by more than ``altitude_error`` (a fraction,
      authors' code: 60 %).

    Args:
        nearest_distance: ``(W, D)`` each drone's distance to its nearest other active drone, m (inf if none).
        drone_mask: ``(W, D)`` bool, the drones that fly.
        centroid_distance: ``(W,)`` m.
        altitude: ``(W, D)`` m.
        target_altitude: m.
    """
    active_nearest = np.where(drone_mask, nearest_distance, np.inf)
    lost = drone_mask & (nearest_distance > config.isolation_distance)
    off = drone_mask & (np.abs(altitude - target_altitude) > config.altitude_error * target_altitude)
    return {
        "collision": (active_nearest < config.collision_distance).any(1),
        "isolation": lost.any(1),
        "centroid_distance": centroid_distance > config.centroid_distance,
        "altitude": off.any(1),
    }


def success_enabled(config: TerminationConfig) -> bool:
    """Whether any success condition is configured (otherwise success never fires)."""
    return config.success_effectiveness is not None or config.success_centroid_distance is not None


def success_condition(
    effectiveness: np.ndarray | None, centroid_distance: np.ndarray, config: TerminationConfig
) -> np.ndarray:
    """``(W,)`` bool: every configured success condition holds (none configured: never).

    Args:
        effectiveness: ``(W,)`` percentage of cows enclosed (may be None when not configured).
        centroid_distance: ``(W,)`` m.
    """
    ok = np.full(centroid_distance.shape, success_enabled(config))
    if config.success_effectiveness is not None:
        ok &= effectiveness >= config.success_effectiveness
    if config.success_centroid_distance is not None:
        ok &= centroid_distance <= config.success_centroid_distance
    return ok


def end_reason(endings: dict[str, np.ndarray], world: int) -> str | None:
    """The first ending (in :data:`ENDINGS` order) that fired in ``world``, or None."""
    for name in ENDINGS:
        if endings[name][world]:
            return name
    return None
