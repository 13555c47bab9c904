"""The drive task's goal paddock (issue 16, ``task=drive``): where it lies in each episode.

The paddock is a circle of ``env.goal.radius`` whose centre lies ``env.goal.distance`` from the herd's spawn
centre: with ``bearing: away`` on the ray from the origin (the drones' spawn area) through the herd's centre,
beyond the herd, so the drones start behind the herd as a musterer does; with ``random`` at a bearing drawn
per scenario from its own seed child (``SeedSequence(seed, spawn_key=(scenario_id, 4))``, which
:func:`herdctl.world.scenario.sample_scenarios` and the cattle stream do not use), by rejection from the
unit square (no trigonometry, so a seed gives the same goal bit for bit on every machine).
Shapes: ``k`` episodes, centres ``(k, 2)`` m.
"""

from __future__ import annotations

import numpy as np

from herdctl.config.schema import GoalConfig
from herdctl.world.scenario import unit_vector

_GOAL_CHILD = 4  # child of SeedSequence(seed, spawn_key=(scenario_id,)) that draws a random goal bearing
_TINY = 1e-9  # m: a herd centre this close to the origin has no "away" direction (+x is taken)


def _random_bearing(seed: int, scenario_id: int) -> np.ndarray:
    """A uniform unit vector ``(2,)`` of scenario ``scenario_id`` of ``seed``."""
    rng = np.random.Generator(
        np.random.PCG64(np.random.SeedSequence(seed, spawn_key=(scenario_id, _GOAL_CHILD)))
    )
    return unit_vector(rng)


def goal_centres(
    goal: GoalConfig, herd_centre: np.ndarray, seed: int = 0, scenario_ids: np.ndarray | None = None
) -> np.ndarray:
    """The paddock's centre ``(k, 2)``, m, of ``k`` episodes whose herds spawn around ``herd_centre``
    ``(k, 2)``. ``bearing: random`` needs the scenario ids ``(k,)``; a scene set by hand (None) takes
    ``away``."""
    centre = np.asarray(herd_centre, dtype=float).reshape(-1, 2)
    if goal.bearing == "random" and scenario_ids is not None:
        ids = np.asarray(scenario_ids, dtype=np.int64).reshape(-1)
        unit = np.stack([_random_bearing(seed, int(s)) for s in ids]) if ids.size else np.zeros((0, 2))
    else:
        norm = np.sqrt((centre * centre).sum(-1, keepdims=True))
        unit = np.where(norm > _TINY, centre / np.maximum(norm, _TINY), np.array([1.0, 0.0]))
    return centre + goal.distance * unit
