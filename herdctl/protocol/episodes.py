"""Per-episode metrics from a batch's series, and their summary per controller and drone count.

Definitions (documented here because the paper leaves them open):

- ``final_effectiveness``: the effectiveness at the episode's last step (0 after a collision, as the paper
  scores collision-ended episodes); ``peak_effectiveness``: its maximum over the episode.
- ``first_nonzero_step`` / ``peak_step``: the first step with a non-zero score / the first step at the
  peak (paper Figure 4); -1 if the score was never non-zero.
- ``collided`` / ``collision_step``: whether and when a drone-drone collision ended the episode.
- ``unsafe_drone_steps``: steps with two drones closer than the collision distance;
  ``unsafe_cow_steps``: steps with a drone closer than ``min_cow_distance`` to a cow.
- ``convergence_step``: the first step after which the centroid distance stays within 5 % of its starting
  value of its final value (a band scaled by the approach, so it does not depend on the herd's jitter at
  the end); the paper's Figure 5(h).
- ``fragmentation_final`` / ``fragmentation_max``: connected groups of cows at the alpha range.

The columns of ``episodes.csv`` are :data:`herdctl.tracking.formats.EPISODE_COLUMNS`, then the safety
shield's, :data:`~herdctl.tracking.formats.SHIELD_COLUMNS`:

- ``shield``: which shield was on (``off``, ``drones``, ``full``;
  :attr:`herdctl.config.schema.ShieldConfig.label`).
- ``interventions``: steps in which the shield changed at least one drone's command;
  ``intervened_drone_steps``: drone-steps it changed (a step with three drones changed counts 3).
- ``mean_change``: the mean size of its change over the drone-steps it changed, m/s (0 if none).
- ``infeasible_steps``: steps in which at least one drone's QP was infeasible (the fallback flew).

The herd's and the drive task's columns (:data:`~herdctl.tracking.formats.HERD_COLUMNS`, after the
shield's; issue 16):

- ``task``: ``encircle`` or ``drive`` (``env.goal.task``); ``herd_size``: cows in the episode.
- ``max_cow_speed``: the fastest any cow moved in the episode, m/s (a stress proxy: calm cows top out at
  ``env.cattle.max_speed``, panicking ones at ``env.cattle.panic.flight_speed``).
- ``stray_cows``: cows lost at the episode's end: outside the herd's largest group (cows joined within the
  alpha range, as ``fragmentation_*``) and, with a goal paddock, outside the paddock.
- ``goal_fraction_final`` / ``goal_fraction_max``: the share of the herd inside the goal paddock at the end
  / at best (NaN without a paddock); ``goal_time_80_s`` / ``goal_time_90_s``: seconds until at least 80 %
  / 90 % of the herd were in (-1: never); ``goal_distance_final``: the herd centroid's distance to the
  paddock's centre at the end, m (NaN without one). The closest drone-cow distance is ``min_cow_distance``
  and the herd's fragmentation ``fragmentation_final`` / ``fragmentation_max`` above.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from herdctl.protocol.play import BatchResult

CONVERGENCE_BAND = 0.05  # fraction of the starting centroid distance


def first_time(values: np.ndarray, threshold: float, dt: float) -> float:
    """Seconds until ``values`` (one per step from step 0) first reach ``threshold``; -1 if they never do."""
    reached = np.flatnonzero(values >= threshold - 1e-12)
    return float(reached[0] * dt) if reached.size else -1.0


def convergence_step(series: np.ndarray, band: float = CONVERGENCE_BAND) -> int:
    """First step after which ``series`` stays within ``band x series[0]`` of its last value."""
    values = series[~np.isnan(series)]
    if values.size == 0:
        return -1
    tolerance = band * abs(values[0])
    outside = np.flatnonzero(np.abs(values - values[-1]) > tolerance)
    return int(outside[-1] + 1) if outside.size else 0


def episode_rows(
    batch: BatchResult, controller: str, collision_distance: float, min_cow_distance: float
) -> list[dict[str, Any]]:
    """One row per episode of ``batch``, with :data:`~herdctl.tracking.formats.EPISODE_COLUMNS` and
    :data:`~herdctl.tracking.formats.SHIELD_COLUMNS`."""
    rows = []
    for j, scenario in enumerate(batch.scenario_ids.tolist()):
        last = int(batch.steps[j])
        s = {name: values[: last + 1, j] for name, values in batch.series.items()}
        eff = s["effectiveness"]
        collided = batch.ending[j] == "collision"
        final = 0.0 if collided else float(eff[-1])
        nonzero = np.flatnonzero(eff > 0)
        peak = float(eff.max())
        frag = batch.fragmentation[: last // batch.fragmentation_stride + 1, j]
        frag = frag[~np.isnan(frag)]
        changed = s["shield_changed"][1:]  # step 0 is the start: nothing was shielded yet
        rows.append(
            {
                "controller": controller,
                "drone_count": batch.drone_count,
                "episode": int(scenario),
                "steps": last,
                "duration_s": last * batch.dt,
                "ending": str(batch.ending[j]),
                "collided": bool(collided),
                "collision_step": last if collided else -1,
                "final_effectiveness": final,
                "peak_effectiveness": peak,
                "mean_effectiveness": float(eff.mean()),
                "first_nonzero_step": int(nonzero[0]) if nonzero.size else -1,
                "peak_step": int(np.argmax(eff)) if nonzero.size else -1,
                "unsafe_drone_steps": int((s["min_drone_distance"] < collision_distance).sum()),
                "unsafe_cow_steps": int((s["min_cow_distance"] < min_cow_distance).sum()),
                "min_drone_distance": float(s["min_drone_distance"].min()),
                "min_cow_distance": float(s["min_cow_distance"].min()),
                "fragmentation_final": int(frag[-1]) if frag.size else 1,
                "fragmentation_max": int(frag.max()) if frag.size else 1,
                "centroid_distance_start": float(s["centroid_distance"][0]),
                "centroid_distance_final": float(s["centroid_distance"][-1]),
                "convergence_step": convergence_step(s["centroid_distance"]),
                "drone_range_final": float(s["drone_range"][-1]),
                "cattle_range_final": float(s["cattle_range"][-1]),
                "evenness_final": float(s["evenness"][-1]),
                "shield": batch.shield,
                "interventions": int((changed > 0).sum()),
                "intervened_drone_steps": int(changed.sum()),
                "mean_change": float(s["shield_change"][1:].sum() / changed.sum()) if changed.sum() else 0.0,
                "infeasible_steps": int((s["shield_infeasible"][1:] > 0).sum()),
                **_herd_columns(batch, j, s),
            }
        )
    return rows


def _herd_columns(batch: BatchResult, j: int, s: dict[str, np.ndarray]) -> dict[str, Any]:
    """The :data:`~herdctl.tracking.formats.HERD_COLUMNS` of episode ``j`` of ``batch`` (``s``: its series
    up to its last step)."""
    goal = s.get("goal_fraction")
    drive = batch.goal_centre is not None and goal is not None
    if drive:
        end = np.array([s["herd_x"][-1], s["herd_y"][-1]]) - batch.goal_centre[j]
    return {
        "task": "drive" if drive else "encircle",
        "herd_size": batch.herd_size,
        "max_cow_speed": float(np.nanmax(s["max_cow_speed"])) if "max_cow_speed" in s else float("nan"),
        "stray_cows": int(batch.stray_cows[j]) if batch.stray_cows is not None else -1,
        "goal_fraction_final": float(goal[-1]) if drive else float("nan"),
        "goal_fraction_max": float(np.nanmax(goal)) if drive else float("nan"),
        "goal_time_80_s": first_time(goal, 0.8, batch.dt) if drive else -1.0,
        "goal_time_90_s": first_time(goal, 0.9, batch.dt) if drive else -1.0,
        "goal_distance_final": float(np.sqrt(end @ end)) if drive else float("nan"),
    }


def summarise(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Per controller and drone count: effectiveness mean, median, quartiles; collisions, unsafe episodes
    and the closest approaches; the shield's work (where the rows have its columns); timing."""
    groups: dict[tuple[str, int, int], list[dict[str, Any]]] = {}
    for row in rows:
        size = int(row.get("herd_size") or 0)
        groups.setdefault((row["controller"], size, row["drone_count"]), []).append(row)
    out = []
    for (controller, size, count), members in sorted(groups.items()):
        eff = np.array([r["final_effectiveness"] for r in members])
        first = np.array([r["first_nonzero_step"] for r in members if r["first_nonzero_step"] >= 0])
        peak = np.array([r["peak_step"] for r in members if r["peak_step"] >= 0])
        conv = np.array([r["convergence_step"] for r in members if r["convergence_step"] >= 0])
        out.append(
            {
                "controller": controller,
                "drone_count": count,
                "episodes": len(members),
                "effectiveness_mean": float(eff.mean()),
                "effectiveness_median": float(np.median(eff)),
                "effectiveness_q1": float(np.percentile(eff, 25)),
                "effectiveness_q3": float(np.percentile(eff, 75)),
                "collisions": int(sum(r["collided"] for r in members)),
                "unsafe_episodes": int(
                    sum(r["unsafe_drone_steps"] > 0 or r["unsafe_cow_steps"] > 0 for r in members)
                ),
                "min_drone_distance": float(min(r["min_drone_distance"] for r in members)),
                "min_cow_distance": float(min(r["min_cow_distance"] for r in members)),
                **_shield_summary(members),
                "first_nonzero_step_mean": float(first.mean()) if first.size else None,
                "peak_step_mean": float(peak.mean()) if peak.size else None,
                "convergence_step_median": float(np.median(conv)) if conv.size else None,
                **({"herd_size": size} if size else {}),
                **_drive_summary(members),
            }
        )
    return out


def _drive_summary(members: list[dict[str, Any]]) -> dict[str, Any]:
    """The herd's and the drive task's part of a summary row (rows with
    :data:`~herdctl.tracking.formats.HERD_COLUMNS`): the fastest cow, cows lost, and with a goal paddock
    the share of episodes with 80 % / 90 % of the herd in, the mean final
    share in, and the median time to 90 % of the episodes that got there."""
    if not members or "max_cow_speed" not in members[0]:
        return {}
    out: dict[str, Any] = {
        "max_cow_speed_mean": float(np.mean([r["max_cow_speed"] for r in members])),
        "max_cow_speed_max": float(max(r["max_cow_speed"] for r in members)),
        "stray_cows_mean": float(np.mean([r["stray_cows"] for r in members])),
    }
    if all(r.get("task") == "drive" for r in members):
        t90 = [r["goal_time_90_s"] for r in members if r["goal_time_90_s"] >= 0]
        out.update(
            {
                "goal_80_rate": float(np.mean([r["goal_time_80_s"] >= 0 for r in members])),
                "goal_90_rate": float(np.mean([r["goal_time_90_s"] >= 0 for r in members])),
                "goal_fraction_final_mean": float(np.mean([r["goal_fraction_final"] for r in members])),
                "goal_time_90_median_s": float(np.median(t90)) if t90 else None,
            }
        )
    return out


def _shield_summary(members: list[dict[str, Any]]) -> dict[str, Any]:
    """The shield's part of a summary row: its name, mean interventions and change per episode, infeasible
    steps in all; empty for rows without the shield columns (tables written before them)."""
    if not members or "interventions" not in members[0]:
        return {}
    drone_steps = sum(r["intervened_drone_steps"] for r in members)
    return {
        "shield": ",".join(sorted({str(r["shield"]) for r in members})),
        "interventions_mean": float(np.mean([r["interventions"] for r in members])),
        "intervened_drone_steps": int(drone_steps),
        "mean_change": (
            float(sum(r["mean_change"] * r["intervened_drone_steps"] for r in members) / drone_steps)
            if drone_steps
            else 0.0
        ),
        "infeasible_steps": int(sum(r["infeasible_steps"] for r in members)),
    }
