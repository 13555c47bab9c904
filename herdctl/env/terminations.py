"""Episode ends, each by name (authors' code, ``CattleAviary``): failures and success terminate, the time
limit truncates (the authors' code calls every failure a truncation; herdctl, like Gymnasium, does not).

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

    :param nearest_distance: ``(W, D)`` each drone's distance to its nearest other active drone, m (inf if
        none).
    :param drone_mask: ``(W, D)`` bool, the drones that fly.
    :param centroid_distance: ``(W,)`` m.
    :param altitude: ``(W, D)`` m.
    :param target_altitude: m.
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
    return (
        config.success_effectiveness is not None
        or config.success_centroid_distance is not None
        or config.success_spacing_tolerance is not None
        or config.success_goal_fraction is not None
    )


def spacing_within(closest: np.ndarray, d_star: np.ndarray | float, config: TerminationConfig) -> np.ndarray:
    """``(W,)`` bool: the closest two drones of each world are within ``d* (1 +- success_spacing_tolerance)``
    (strictly inside with ``success_strict``). Like the authors' formation test
    (``CattleAviary._computeTerminated``) it judges only the smallest distance between any two drones.

    :param closest: ``(W,)`` the smallest distance between two flying drones, m (inf with one drone).
    :param d_star: desired spacing, m, one value or ``(W,)``.
    """
    tol = config.success_spacing_tolerance
    if tol is None:
        return np.ones(closest.shape, dtype=bool)
    lo, hi = np.asarray(d_star) * (1.0 - tol), np.asarray(d_star) * (1.0 + tol)
    if config.success_strict:
        return (closest > lo) & (closest < hi)
    return (closest >= lo) & (closest <= hi)


def success_condition(
    effectiveness: np.ndarray | None,
    centroid_distance: np.ndarray,
    config: TerminationConfig,
    spacing_held: np.ndarray | None = None,
    goal_fraction: np.ndarray | None = None,
) -> np.ndarray:
    """``(W,)`` bool: every configured success condition holds (none configured: never).

    - ``success_effectiveness``: at least this share of cows enclosed (strictly more with ``success_strict``).
    - ``success_centroid_distance``: the drones' centroid within this of the herd's (strictly).
    - ``success_spacing_tolerance``: the spacing test of :func:`spacing_within` has held for
      ``success_spacing_hold`` seconds, as counted by the caller in ``spacing_held``.
    - ``success_goal_fraction`` (task=drive): at least this share of the herd inside the goal paddock.

    :param effectiveness: ``(W,)`` percentage of cows enclosed (may be None when not configured).
    :param centroid_distance: ``(W,)`` m.
    :param config: the thresholds.
    :param spacing_held: ``(W,)`` s the spacing test has held without a break, including this step (0 where it
        fails); needed only when the spacing test is configured.
    :param goal_fraction: ``(W,)`` share of the herd inside the goal paddock; needed only when
        ``success_goal_fraction`` is configured.
    """
    ok = np.full(centroid_distance.shape, success_enabled(config))
    strict = config.success_strict
    if config.success_effectiveness is not None:
        threshold = config.success_effectiveness
        ok &= effectiveness > threshold if strict else effectiveness >= threshold
    if config.success_centroid_distance is not None:
        limit = config.success_centroid_distance
        ok &= centroid_distance < limit if strict else centroid_distance <= limit
    if config.success_spacing_tolerance is not None:
        if spacing_held is None:
            raise ValueError("the spacing success test needs spacing_held")
        # Held for at least the hold time; a hold of 0 needs the test to pass this step (held > 0).
        ok &= (spacing_held > 0) & (spacing_held >= config.success_spacing_hold - 1e-9)
    if config.success_goal_fraction is not None:
        if goal_fraction is None:
            raise ValueError("the goal success test needs goal_fraction")
        ok &= goal_fraction >= config.success_goal_fraction - 1e-12
    return ok


def hold_progress(spacing_held: np.ndarray, config: TerminationConfig) -> np.ndarray:
    """``(W,)`` how far each world's spacing success test has run towards its hold, in [0, 1].

    The critic's clock of the success test (``obs.critic_clocks``, a herdctl departure, issue 13): the
    authors' formation test (``CattleAviary._computeTerminated``) ends an episode once its hold timer reaches
    the hold, and neither their networks nor the paper's eq. (8) observe that timer. 1 is the step
    :func:`success_condition` sees the hold complete; a break in the spacing brings it back to 0.

    :param spacing_held: ``(W,)`` s the spacing test has held without a break, including this step, as
        :func:`success_condition` reads it.
    :param config: the level's thresholds; without a spacing test (``success_spacing_tolerance`` None) the
        progress is 0 everywhere, and with a hold of 0 s it is 1 where the test passes this step.
    :return: ``(W,)`` float64, ``spacing_held / success_spacing_hold`` clipped to [0, 1].
    """
    held = np.asarray(spacing_held, dtype=float)
    if config.success_spacing_tolerance is None:
        return np.zeros(held.shape)
    if config.success_spacing_hold <= 0.0:
        return (held > 0.0).astype(float)
    # The success test allows 1e-9 s of rounding in the summed dt: so does the clock, which reads 1 then.
    progress = held / config.success_spacing_hold
    return np.where(held >= config.success_spacing_hold - 1e-9, 1.0, np.clip(progress, 0.0, 1.0))


def end_reason(endings: dict[str, np.ndarray], world: int) -> str | None:
    """The first ending (in :data:`ENDINGS` order) that fired in ``world``, or None."""
    for name in ENDINGS:
        if endings[name][world]:
            return name
    return None
