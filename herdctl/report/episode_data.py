"""The data behind the figures of single episodes over time, from the evaluations' recorded series and scenes.

- paper Figure 5 (a-g): which episode to show (:func:`choose_episode`), its trajectory in four segments
  (:func:`trajectory_segments`), its centroid distance, distribution ranges and evenness next to the spread
  over all episodes of its controller and drone count (:func:`series_band`), gathered in
  :class:`EpisodeFigure`;
- the drive task: each episode's herd path towards its paddock and the fraction inside it over time
  (:func:`drive_groups`).

Pure functions throughout; the per-episode table's figures are :mod:`herdctl.report.eval_data`'s.
"""

from __future__ import annotations

import warnings
from collections.abc import Mapping, Sequence
from typing import NamedTuple

import numpy as np

from herdctl.report.errors import ReportInputError
from herdctl.report.eval_data import BASELINE_NAMES, PAPER_FOCUS_DRONES, Label
from herdctl.report.eval_folder import EpisodeSeries, EvalSource
from herdctl.report.logs import SceneFrames
from herdctl.report.table import EpisodeTable

SEGMENTS = 4  # Figure 5 (a-d)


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
