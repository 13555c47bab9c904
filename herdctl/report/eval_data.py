"""The data behind the evaluation figures and tables, computed from the per-episode table and series.

- paper Figure 3: final effectiveness per drone count, one box per controller (:func:`effectiveness_boxes`);
- paper Figure 4: mean step of the first non-zero and of the peak score (:func:`timing_means`);
- paper Figure 5: one episode's trajectory in four segments (:func:`trajectory_segments`), its centroid
  distance, distribution ranges and evenness next to the spread over all episodes of its controller and
  drone count (:func:`series_band`), and the convergence steps (:func:`convergence_steps`);
- collision-ended episodes per drone count next to the paper's 29 of 100 (:func:`collision_counts`);
- several folders or seeds: a comparison table (:func:`comparison_rows`) and paired differences between
  controllers on the same scenarios with a bootstrap interval (:func:`paired_differences`).

A *label* names one controller of one evaluation folder: the controller's name, or ``name [folder]`` when
several folders hold the same controller (seeds, checkpoints). Pure functions throughout.
"""

from __future__ import annotations

import warnings
from collections.abc import Mapping, Sequence
from typing import NamedTuple

import numpy as np

from herdctl.report.errors import ReportInputError
from herdctl.report.inputs import EpisodeSeries, EvalSource, SceneFrames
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
SEGMENTS = 4  # Figure 5 (a-d)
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
    names = [s.name for s in sources]
    labels = []
    for i, c in pairs:
        if count[c] == 1:
            labels.append(Label(c, c, i))
            continue
        where = names[i] if names.count(names[i]) == 1 else f"{sources[i].path.parent.name}/{names[i]}"
        labels.append(Label(f"{c} [{where}]", c, i))
    return labels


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


# -- Figure 5 (a-g) --------------------------------------------------------------------------------------


class EpisodeChoice(NamedTuple):
    """The episode Figure 5 shows.

    :param label: its label.
    :param controller: its controller.
    :param source: index of its folder.
    :param drone_count: drones flying.
    :param episode: the scenario id.
    """

    label: str
    controller: str
    source: int
    drone_count: int
    episode: int


def choose_episode(
    sources: Sequence[EvalSource],
    labels: Sequence[Label],
    table: EpisodeTable,
    *,
    label: str | None = None,
    drone_count: int | None = None,
    episode: int | None = None,
) -> EpisodeChoice:
    """The episode of Figure 5: the given label, drone count and episode, each defaulting as the paper does.

    Defaults: the first label that is not the CBF baseline (the paper shows RL), 8 drones (else the middle
    count it ran), and the lowest-numbered episode with a recorded scene (else with series, else any).

    :raises ReportInputError: a given label, drone count or episode that the evaluation does not hold.
    """
    names = [lab.label for lab in labels]
    if label is None:
        lab = next((x for x in labels if x.controller.lower() not in BASELINE_NAMES), labels[0])
    else:
        matches = [x for x in labels if label in (x.label, x.controller)]
        if not matches:
            raise ReportInputError(f"no controller {label!r} in the evaluations: allowed {', '.join(names)}")
        lab = matches[0]
    mine = table.where(label=lab.label)
    counts = [int(c) for c in mine.ordered("drone_count")]
    if drone_count is None:
        drone_count = PAPER_FOCUS_DRONES if PAPER_FOCUS_DRONES in counts else counts[len(counts) // 2]
    elif drone_count not in counts:
        raise ReportInputError(
            f"{lab.label} was not evaluated with {drone_count} drones: allowed {', '.join(map(str, counts))}"
        )
    episodes = [int(e) for e in mine.where(drone_count=drone_count).ordered("episode")]
    source = sources[lab.source]
    if episode is None:
        scened = sorted(e for (c, k, e) in source.scenes if c == lab.controller and k == drone_count)
        with_series = sorted(
            s.episode
            for s in source.series
            if s.controller == lab.controller and s.drone_count == drone_count
        )
        episode = (scened or with_series or episodes)[0]
    elif episode not in episodes:
        shown = ", ".join(map(str, episodes[:10])) + (" ..." if len(episodes) > 10 else "")
        raise ReportInputError(
            f"{lab.label} at {drone_count} drones has no episode {episode}: allowed {shown}"
        )
    return EpisodeChoice(lab.label, lab.controller, lab.source, int(drone_count), int(episode))


class TrajectorySegments(NamedTuple):
    """Figure 5 (a-d): an episode's positions and the frames of each of its segments.

    :param frames: the episode's positions.
    :param bounds: ``(start, stop)`` frame indices of each segment, ``stop`` inclusive; consecutive segments
        share their boundary frame so the paths join.
    """

    frames: SceneFrames
    bounds: tuple[tuple[int, int], ...]


def segment_bounds(frames: int, segments: int = SEGMENTS) -> tuple[tuple[int, int], ...]:
    """``segments`` contiguous ranges of ``frames`` frames of (nearly) equal length, sharing boundaries."""
    if frames < 1 or segments < 1:
        raise ValueError(f"need frames >= 1 and segments >= 1, got {frames} and {segments}")
    edges = np.linspace(0, frames - 1, segments + 1).round().astype(int)
    return tuple((int(edges[k]), int(edges[k + 1])) for k in range(segments))


def trajectory_segments(frames: SceneFrames, segments: int = SEGMENTS) -> TrajectorySegments:
    """Split an episode's frames into the paper's four sequential segments."""
    return TrajectorySegments(frames, segment_bounds(len(frames.times), segments))


class SeriesBand(NamedTuple):
    """One series over all episodes of a group: per sample, the median and quartiles of the episodes
    still running.

    :param name: the series, e.g. ``centroid_distance``.
    :param time: ``(S,)`` seconds since the episode's start.
    :param median: ``(S,)``.
    :param q1: ``(S,)`` 25th percentile.
    :param q3: ``(S,)`` 75th percentile.
    :param count: ``(S,)`` episodes with a value at each sample.
    :param episodes: episodes in the group.
    """

    name: str
    time: np.ndarray
    median: np.ndarray
    q1: np.ndarray
    q3: np.ndarray
    count: np.ndarray
    episodes: int


def series_band(series: Sequence[EpisodeSeries], name: str) -> SeriesBand:
    """The :class:`SeriesBand` of ``name`` over ``series`` (episodes of one controller and drone count).

    Episodes that ended earlier contribute only while they ran.

    :raises ValueError: no episodes, or episodes sampled at different rates.
    """
    if not series:
        raise ValueError("a series band needs at least one episode")
    dts = {round(s.dt, 12) for s in series}
    if len(dts) > 1:
        raise ValueError(f"episodes are sampled at different rates {sorted(dts)} s: expected one")
    arrays = [s.series.get(name, np.zeros(0)) for s in series]
    length = max(a.size for a in arrays)
    stack = np.full((len(arrays), length), np.nan)
    for i, a in enumerate(arrays):
        stack[i, : a.size] = a
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # samples past every episode's end: NaN
        q1, median, q3 = np.nanpercentile(stack, [25, 50, 75], axis=0) if length else (np.zeros(0),) * 3
    return SeriesBand(
        name, np.arange(length) * series[0].dt, median, q1, q3, np.isfinite(stack).sum(0), len(arrays)
    )


def group_series(series: Sequence[EpisodeSeries], controller: str, drone_count: int) -> list[EpisodeSeries]:
    """The episodes of one controller at one drone count, in episode order."""
    return sorted(
        (s for s in series if s.controller == controller and s.drone_count == drone_count),
        key=lambda s: s.episode,
    )


class EpisodeFigure(NamedTuple):
    """What Figure 5 draws.

    :param title: the figure's title (which controller, drones, episode).
    :param segments: the trajectory panel, ``None`` if no scene was recorded for the episode.
    :param episode: the episode's series (``None`` if not recorded), name -> ``(S,)``.
    :param dt: seconds per sample of the series.
    :param bands: name -> band over all episodes of its controller and drone count.
    :param sample_to_step: multiply a sample's time in seconds by this to get control steps (None: seconds).
    :param convergence: label -> convergence steps of its episodes.
    :param labels: the labels, in order.
    :param controller: the episode's controller (whose colour its drones take:
        :func:`herdctl.tracking.palette.controller_colour`).
    """

    title: str
    segments: TrajectorySegments | None
    episode: Mapping[str, np.ndarray] | None
    dt: float
    bands: Mapping[str, SeriesBand]
    sample_to_step: float | None
    convergence: Mapping[str, np.ndarray]
    labels: Sequence[Label]
    controller: str = ""


class DriveGroup(NamedTuple):
    """The drive task's figure data of one controller at one drone count (task=drive; issue 16).

    :param controller: the controller's name.
    :param drone_count: drones flying.
    :param paths: one ``(S, 2)`` herd-centroid path per episode, m, in the episode's goal frame: the herd's
        start at the origin and the paddock's centre on the +x axis, so that every episode's paddock is the
        same circle (at ``distance``, of ``radius``).
    :param distance: the paddock centre's distance from the herd's start, m (the mean over episodes).
    :param radius: the paddock's radius, m.
    :param fraction: the share of the herd inside the paddock over time (:class:`SeriesBand`).
    :param records: each episode's goal record (its ``/eval/episodes`` ``goal``: the paddock and the
        episode's goal metrics, ``episodes.csv``'s herd columns).
    """

    controller: str
    drone_count: int
    paths: list[np.ndarray]
    distance: float
    radius: float
    fraction: SeriesBand
    records: list[dict]


def drive_groups(series: Sequence[EpisodeSeries]) -> list[DriveGroup]:
    """The :class:`DriveGroup` of every controller and drone count whose episodes had a goal paddock and
    recorded the herd's path (``herd_x``, ``herd_y``) and ``goal_fraction``; empty for encirclement."""
    drive = [
        s for s in series if s.goal is not None and {"herd_x", "herd_y", "goal_fraction"} <= set(s.series)
    ]
    groups = []
    for controller, count in sorted({(s.controller, s.drone_count) for s in drive}):
        members = group_series(drive, controller, count)
        paths, distances = [], []
        for s in members:
            xy = np.stack([s.series["herd_x"], s.series["herd_y"]], -1)
            xy = xy[np.isfinite(xy).all(-1)]
            to_goal = np.array([float(s.goal["x"]), float(s.goal["y"])]) - xy[0]
            length = float(np.hypot(*to_goal))
            u = to_goal / length if length > 0 else np.array([1.0, 0.0])
            rel = xy - xy[0]
            paths.append(np.stack([rel @ u, rel @ np.array([-u[1], u[0]])], -1))
            distances.append(length)
        groups.append(
            DriveGroup(
                controller,
                count,
                paths,
                float(np.mean(distances)),
                float(members[0].goal["radius"]),
                series_band(members, "goal_fraction"),
                [dict(s.goal) for s in members],
            )
        )
    return groups
