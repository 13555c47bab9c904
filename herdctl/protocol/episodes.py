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

- ``shield``: which shield was on (``off``, ``drones``, ``full``; :attr:`herdctl.config.ShieldConfig.label`).
- ``interventions``: steps in which the shield changed at least one drone's command;
  ``intervened_drone_steps``: drone-steps it changed (a step with three drones changed counts 3).
- ``mean_change``: the mean size of its change over the drone-steps it changed, m/s (0 if none).
- ``infeasible_steps``: steps in which at least one drone's QP was infeasible (the fallback flew).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from herdctl.protocol.play import BatchResult

CONVERGENCE_BAND = 0.05  # fraction of the starting centroid distance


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
            }
        )
    return rows


def summarise(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Per controller and drone count: effectiveness mean, median, quartiles; collisions, unsafe episodes
    and the closest approaches; the shield's work (where the rows have its columns); timing."""
    groups: dict[tuple[str, int], list[dict[str, Any]]] = {}
    for row in rows:
        groups.setdefault((row["controller"], row["drone_count"]), []).append(row)
    out = []
    for (controller, count), members in sorted(groups.items()):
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
