"""The data behind the evaluation figures and tables, computed from the per-episode table and series.

- paper Figure 3: final effectiveness per drone count, one box per controller (:func:`effectiveness_boxes`);
- paper Figure 4: mean step of the first non-zero and of the peak score (:func:`timing_means`);
- paper Figure 5 (h): the convergence steps (:func:`convergence_steps`; the episode shown and its series
  are :mod:`herdctl.report.episode_data`'s);
- collision-ended episodes per drone count next to the paper's 29 of 100 (:func:`collision_counts`);
- several folders or seeds: a comparison table (:func:`comparison_rows`) and paired differences between
  controllers on the same scenarios with a bootstrap interval (:func:`paired_differences`).

A *label* names one controller of one evaluation folder: the controller's name, or ``name [folder]`` when
several folders hold the same controller (seeds, checkpoints). Pure functions throughout.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import NamedTuple

import numpy as np

from herdctl.report.eval_folder import EvalSource
from herdctl.report.stats import (
    BOOTSTRAP_RESAMPLES,
    CONFIDENCE,
    BoxStats,
    ConfidenceInterval,
    bootstrap_mean_ci,
    box_stats,
)
from herdctl.report.table import EpisodeTable

# Paper section 5: RL episodes at 8 drones ended by a drone-drone collision (zero score), of 100.
PAPER_COLLISIONS: dict[int, tuple[int, int, str]] = {8: (29, 100, "RL")}
PAPER_FOCUS_DRONES = 8  # Figure 4 shows the 8-drone scenario
BASELINE_NAMES = frozenset({"cbf"})


class Label(NamedTuple):
    """One controller of one evaluation folder.

    :param label: the name shown in figures and tables.
    :param controller: the controller's name in ``episodes.csv``.
    :param source: index of its folder among the evaluation inputs.
    """

    label: str
    controller: str
    source: int


def source_labels(sources: Sequence[EvalSource]) -> list[Label]:
    """Labels of every controller of every folder, in input order; a controller found in several folders
    is told apart by its folder's name (and its parent's, if names repeat)."""
    pairs = [(i, c) for i, s in enumerate(sources) for c in s.table.ordered("controller")]
    count: dict[str, int] = {}
    for _, c in pairs:
        count[c] = count.get(c, 0) + 1
    wheres = _distinct_tails([s.path for s in sources])
    labels = []
    for i, c in pairs:
        labels.append(Label(c, c, i) if count[c] == 1 else Label(f"{c} [{wheres[i]}]", c, i))
    return labels


def _distinct_tails(paths: Sequence[Path]) -> list[str]:
    """Each path's shortest tail (its name, then its parent's too, ...) that no other path shares, e.g.
    ``a-run/evals/test8`` beside ``b-run/evals/test8``."""
    parts = [p.resolve().parts for p in paths]
    tails = []
    for i, mine in enumerate(parts):
        depth = 1
        while depth < len(mine) and any(
            other[-depth:] == mine[-depth:] for j, other in enumerate(parts) if j != i
        ):
            depth += 1
        tails.append("/".join(mine[-depth:]))
    return tails


def combined_table(sources: Sequence[EvalSource], labels: Sequence[Label]) -> EpisodeTable:
    """Every folder's episodes in one table with ``label`` and ``source`` columns."""
    parts = []
    for lab in labels:
        t = sources[lab.source].table.where(controller=lab.controller)
        t = t.with_column("label", [lab.label] * len(t)).with_column("source", [lab.source] * len(t))
        parts.append(t)
    return EpisodeTable.concat(parts)


# -- Figure 3 --------------------------------------------------------------------------------------------


class BoxGroup(NamedTuple):
    """One box of Figure 3: a label's final effectiveness at one drone count.

    :param label: the controller label.
    :param drone_count: drones flying.
    :param values: ``(n,)`` final effectiveness of each episode, %.
    :param stats: their summary.
    """

    label: str
    drone_count: int
    values: np.ndarray
    stats: BoxStats


def effectiveness_boxes(table: EpisodeTable, metric: str = "final_effectiveness") -> list[BoxGroup]:
    """Per drone count (ascending), per label (input order): the episodes' ``metric`` values."""
    out = []
    for count in table.ordered("drone_count"):
        at = table.where(drone_count=count)
        for label in table.ordered("label"):
            values = at.where(label=label)[metric].astype(float)
            if values.size:
                out.append(BoxGroup(label, int(count), values, box_stats(values)))
    return out


# -- Figure 4 --------------------------------------------------------------------------------------------


class TimingRow(NamedTuple):
    """Figure 4: when a label's episodes first scored and peaked.

    :param label: the controller label.
    :param drone_count: drones flying; ``None`` for all drone counts pooled.
    :param episodes: episodes in the group.
    :param first_nonzero_mean: mean step of the first non-zero score over episodes that scored (else None).
    :param peak_mean: mean step of the peak score over those episodes (else None).
    :param scored: episodes that ever scored above zero (the others have step -1 and are left out).
    :param step_s: seconds per control step of the group's episodes (None: unknown).
    """

    label: str
    drone_count: int | None
    episodes: int
    first_nonzero_mean: float | None
    peak_mean: float | None
    scored: int
    step_s: float | None = None

    def seconds(self, steps: float | None) -> float | None:
        """``steps`` control steps of this group in seconds (None when either is unknown)."""
        return None if steps is None or self.step_s is None else steps * self.step_s


def _timing(label: str, count: int | None, group: EpisodeTable) -> TimingRow:
    first = group["first_nonzero_step"]
    peak = group["peak_step"]
    first = first[first >= 0]
    peak = peak[peak >= 0]
    return TimingRow(
        label,
        count,
        len(group),
        float(first.mean()) if first.size else None,
        float(peak.mean()) if peak.size else None,
        int(first.size),
        control_step_s(group),
    )


def timing_means(table: EpisodeTable) -> list[TimingRow]:
    """Per label: one row per drone count (ascending), then one for all counts pooled (``None``)."""
    rows = []
    for label in table.ordered("label"):
        mine = table.where(label=label)
        for count in mine.ordered("drone_count"):
            rows.append(_timing(label, int(count), mine.where(drone_count=count)))
        rows.append(_timing(label, None, mine))
    return rows


def timing_gaps(rows: Sequence[TimingRow], labels: Sequence[str], focus: int) -> list[str]:
    """Why Figure 4 draws no bar for a label at ``focus`` drones, and no line over the drone counts: one
    sentence per label that lacks them (not evaluated at ``focus`` drones, or no episode scored above 0)."""
    notes = []
    for label in labels:
        mine = [r for r in rows if r.label == label and r.drone_count is not None]
        at = next((r for r in mine if r.drone_count == focus), None)
        if at is None:
            notes.append(f"{label}: no bars, not evaluated at {focus} drones")
        elif not at.scored:
            notes.append(
                f"{label}: no bars, none of its {at.episodes} episodes at {focus} drones scored above 0"
            )
        never = [r.drone_count for r in mine if not r.scored]
        if mine and len(never) == len(mine):
            notes.append(f"{label}: no line, no episode scored above 0 at any drone count")
        elif never:
            counts = ", ".join(str(c) for c in never)
            notes.append(f"{label}: no point at {counts} drones, no episode there scored above 0")
    return notes


# -- collisions ------------------------------------------------------------------------------------------


class CollisionRow(NamedTuple):
    """Collision-ended episodes of a label at one drone count.

    :param drone_count: drones flying.
    :param label: the controller label.
    :param collisions: episodes ended by a drone-drone collision.
    :param episodes: episodes in the group.
    :param unsafe: episodes with any unsafe step (drones or a drone and a cow too close).
    """

    drone_count: int
    label: str
    collisions: int
    episodes: int
    unsafe: int


def collision_counts(table: EpisodeTable) -> list[CollisionRow]:
    """Per drone count (ascending), per label (input order)."""
    rows = []
    for count in table.ordered("drone_count"):
        at = table.where(drone_count=count)
        for label in table.ordered("label"):
            g = at.where(label=label)
            if len(g):
                unsafe = (g["unsafe_drone_steps"] > 0) | (g["unsafe_cow_steps"] > 0)
                rows.append(
                    CollisionRow(int(count), label, int(g["collided"].sum()), len(g), int(unsafe.sum()))
                )
    return rows


def paper_collisions(drone_count: int) -> str:
    """The paper's figure at a drone count, as text (``"29/100 (RL)"``), or ``"-"`` where it gives none."""
    found = PAPER_COLLISIONS.get(drone_count)
    return f"{found[0]}/{found[1]} ({found[2]})" if found else "-"


# -- Figure 5 (h) ----------------------------------------------------------------------------------------


def convergence_steps(table: EpisodeTable) -> dict[str, np.ndarray]:
    """Per label, the episodes' ``convergence_step`` (all drone counts; episodes that never converged, -1,
    are left out)."""
    out = {}
    for label in table.ordered("label"):
        steps = table.where(label=label)["convergence_step"]
        out[label] = steps[steps >= 0].astype(float)
    return out


def control_step_s(table: EpisodeTable) -> float | None:
    """Seconds per control step (``duration_s / steps``, median over episodes), or ``None`` if unknown."""
    ok = (table["steps"] > 0) & np.isfinite(table["duration_s"])
    if not ok.any():
        return None
    return float(np.median(table["duration_s"][ok] / table["steps"][ok]))


# -- comparison and paired differences -------------------------------------------------------------------


class ComparisonRow(NamedTuple):
    """One line of the comparison table: a label, or a controller over several folders.

    :param label: the label, or ``"<controller> (k folders)"``.
    :param folders: folders pooled (1 for a label).
    :param episodes: episodes.
    :param effectiveness: summary of the final effectiveness, %.
    :param collision_rate: fraction of episodes ended by a collision.
    :param first_nonzero_mean: mean first non-zero step (episodes that scored).
    :param peak_mean: mean peak step (episodes that scored).
    :param convergence_median: median convergence step (episodes that converged).
    :param spread: standard deviation (ddof 1) of the folders' mean final effectiveness; None for one folder.
    """

    label: str
    folders: int
    episodes: int
    effectiveness: BoxStats
    collision_rate: float
    first_nonzero_mean: float | None
    peak_mean: float | None
    convergence_median: float | None
    spread: float | None


def _comparison(label: str, group: EpisodeTable, folders: int, spread: float | None) -> ComparisonRow:
    timing = _timing(label, None, group)
    conv = group["convergence_step"]
    conv = conv[conv >= 0]
    return ComparisonRow(
        label,
        folders,
        len(group),
        box_stats(group["final_effectiveness"]),
        float(group["collided"].mean()),
        timing.first_nonzero_mean,
        timing.peak_mean,
        float(np.median(conv)) if conv.size else None,
        spread,
    )


def comparison_rows(table: EpisodeTable, labels: Sequence[Label]) -> list[ComparisonRow]:
    """A row per label, then for each controller held by several folders a pooled row whose ``spread`` is
    the standard deviation of the folders' mean final effectiveness (the seed-to-seed spread)."""
    rows = [_comparison(lab.label, table.where(label=lab.label), 1, None) for lab in labels]
    by_controller: dict[str, list[Label]] = {}
    for lab in labels:
        by_controller.setdefault(lab.controller, []).append(lab)
    for controller, labs in by_controller.items():
        if len(labs) < 2:
            continue
        means = [float(table.where(label=lab.label)["final_effectiveness"].mean()) for lab in labs]
        pooled = table.select(np.isin(table["label"], [lab.label for lab in labs]))
        rows.append(
            _comparison(
                f"{controller} ({len(labs)} folders)", pooled, len(labs), float(np.std(means, ddof=1))
            )
        )
    return rows


class PairedDifference(NamedTuple):
    """Mean of ``a - b`` over the scenarios both labels ran (same drone count and episode).

    :param metric: the column compared, e.g. ``final_effectiveness``.
    :param a: first label.
    :param b: second label.
    :param drone_count: drones flying; ``None`` for all drone counts pooled.
    :param ci: the mean difference and its bootstrap interval (``ci.n`` pairs).
    """

    metric: str
    a: str
    b: str
    drone_count: int | None
    ci: ConfidenceInterval


def paired_values(
    table: EpisodeTable, a: str, b: str, metric: str
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Values of ``metric`` for the scenarios both ``a`` and ``b`` ran, matched on (drone count, episode).

    :return: ``(drone_count, a_values, b_values)``, each ``(n,)``, sorted by drone count then episode.
    """
    ta, tb = table.where(label=a), table.where(label=b)
    va = {
        (int(c), int(e)): float(v)
        for c, e, v in zip(ta["drone_count"], ta["episode"], ta[metric], strict=True)
    }
    vb = {
        (int(c), int(e)): float(v)
        for c, e, v in zip(tb["drone_count"], tb["episode"], tb[metric], strict=True)
    }
    keys = sorted(set(va) & set(vb))
    counts = np.array([k[0] for k in keys], dtype=np.int64)
    return counts, np.array([va[k] for k in keys]), np.array([vb[k] for k in keys])


def paired_differences(
    table: EpisodeTable,
    pairs: Sequence[tuple[str, str]],
    metric: str = "final_effectiveness",
    *,
    resamples: int = BOOTSTRAP_RESAMPLES,
    confidence: float = CONFIDENCE,
    seed: int = 0,
) -> list[PairedDifference]:
    """Per pair, per drone count and pooled: the mean paired difference with a percentile bootstrap interval.

    Each group draws from its own generator seeded with ``(seed, drone_count)`` (pooled: ``(seed, 0)``), so a
    group's interval does not depend on which other groups are computed. Pairs with no common scenario
    give no rows; pairs whose difference is NaN (a missing value) are dropped.
    """
    out = []
    for a, b in pairs:
        counts, va, vb = paired_values(table, a, b, metric)
        diff = va - vb
        ok = np.isfinite(diff)
        counts, diff = counts[ok], diff[ok]
        if diff.size == 0:
            continue
        groups: list[tuple[int | None, np.ndarray]] = [(int(c), diff[counts == c]) for c in np.unique(counts)]
        groups.append((None, diff))
        for count, d in groups:
            rng = np.random.default_rng([seed, count or 0])
            ci = bootstrap_mean_ci(d, resamples=resamples, confidence=confidence, rng=rng)
            out.append(PairedDifference(metric, a, b, count, ci))
    return out


def comparable_pairs(
    sources: Sequence[EvalSource], labels: Sequence[Label]
) -> tuple[list[tuple[str, str]], list[str]]:
    """Label pairs that ran the same scenarios (equal evaluation seeds, or a seed unrecorded), and notes on
    the pairs left out because their seeds differ."""
    pairs, notes = [], []
    for i, a in enumerate(labels):
        for b in labels[i + 1 :]:
            sa, sb = sources[a.source].scenario_seed, sources[b.source].scenario_seed
            if sa is not None and sb is not None and sa != sb:
                notes.append(f"{a.label} and {b.label} are not paired: evaluation seeds {sa} and {sb} differ")
            else:
                pairs.append((a.label, b.label))
    return pairs, notes
