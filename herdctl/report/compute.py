"""The numbers behind every figure and table of ``herdctl report``: :func:`compute_report` reads nothing but
what :func:`~herdctl.report.inputs.load_inputs` gave it and returns them all (:class:`ReportData`)."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

from herdctl.report import episode_data as ep
from herdctl.report import eval_data as ev
from herdctl.report.errors import ReportInputError
from herdctl.report.inputs import Inputs, TrainingRun
from herdctl.report.logs import LogFile, read_scene
from herdctl.report.stats import BOOTSTRAP_RESAMPLES, CONFIDENCE
from herdctl.report.table import EpisodeTable
from herdctl.report.train_data import (
    CURVE_METRICS,
    CurveGroup,
    LearningCurve,
    TimeToQuality,
    curve_band,
    learning_curve,
    smoothed,
    smoothing_window,
    time_to_quality,
)
from herdctl.tracking.formats import eval_scene_topic, train_scene_topic

FIG5_SERIES = ("centroid_distance", "drone_range", "cattle_range", "evenness")
PAIRED_METRICS = ("final_effectiveness", "collided")


@dataclass(frozen=True)
class ReportOptions:
    """What the report shows beyond its defaults.

    :param episode_controller: Figure 5's controller (label or name); default the first that is not CBF.
    :param episode_drones: Figure 5's drone count; default 8 (the paper's), else the middle one.
    :param episode: Figure 5's episode; default the first with a recorded scene.
    :param bootstrap_seed: seed of the paired differences' bootstrap.
    :param resamples: bootstrap resamples.
    :param confidence: the intervals' confidence level.
    """

    episode_controller: str | None = None
    episode_drones: int | None = None
    episode: int | None = None
    bootstrap_seed: int = 0
    resamples: int = BOOTSTRAP_RESAMPLES
    confidence: float = CONFIDENCE


@dataclass
class ReportData:
    """Every number behind the report's figures and tables (see :mod:`herdctl.report.eval_data` and
    :mod:`herdctl.report.train_data` for each).

    Evaluation parts are empty (``None``) without evaluation folders, training parts without runs.
    """

    inputs: Inputs
    labels: list[ev.Label] = field(default_factory=list)
    table: EpisodeTable = field(default_factory=lambda: EpisodeTable({}))
    boxes: list[ev.BoxGroup] = field(default_factory=list)
    timing: list[ev.TimingRow] = field(default_factory=list)
    collisions: list[ev.CollisionRow] = field(default_factory=list)
    comparison: list[ev.ComparisonRow] = field(default_factory=list)
    paired: list[ev.PairedDifference] = field(default_factory=list)
    episode: ep.EpisodeChoice | None = None
    episode_figure: ep.EpisodeFigure | None = None
    curve_groups: list[CurveGroup] = field(default_factory=list)
    run_curves: list[tuple[TrainingRun, LearningCurve]] = field(default_factory=list)
    quality: list[TimeToQuality] = field(default_factory=list)
    train_segments: ep.TrajectorySegments | None = None
    train_segments_title: str = ""
    notes: list[str] = field(default_factory=list)
    drive: list[ep.DriveGroup] = field(default_factory=list)

    @property
    def incomplete(self) -> list[LogFile]:
        """The MCAP files that were cut short, with what was recovered from each."""
        return [log for log in self.inputs.logs if not log.complete]


def compute_report(inputs: Inputs, options: ReportOptions = ReportOptions()) -> ReportData:
    """All figure and table data of a report over ``inputs``."""
    data = ReportData(inputs, notes=list(inputs.notes))
    if inputs.evals:
        _compute_eval(data, options)
    if inputs.runs:
        _compute_train(data)
    return data


def _compute_eval(data: ReportData, options: ReportOptions) -> None:
    sources = data.inputs.evals
    data.labels = ev.source_labels(sources)
    data.table = table = ev.combined_table(sources, data.labels)
    data.boxes = ev.effectiveness_boxes(table)
    data.timing = ev.timing_means(table)
    data.notes.extend(
        f"Figure 4: {gap}"
        for gap in ev.timing_gaps(data.timing, [lab.label for lab in data.labels], ev.PAPER_FOCUS_DRONES)
    )
    data.collisions = ev.collision_counts(table)
    data.comparison = ev.comparison_rows(table, data.labels)
    pairs, notes = ev.comparable_pairs(sources, data.labels)
    data.notes.extend(notes)
    for metric in PAIRED_METRICS:
        data.paired.extend(
            ev.paired_differences(
                table,
                pairs,
                metric,
                resamples=options.resamples,
                confidence=options.confidence,
                seed=options.bootstrap_seed,
            )
        )
    choice = ep.choose_episode(
        sources,
        data.labels,
        table,
        label=options.episode_controller,
        drone_count=options.episode_drones,
        episode=options.episode,
    )
    data.episode = choice
    data.episode_figure = _episode_figure(data, choice)
    # One drive group per controller of each folder (its label), as the other tables: two drive runs'
    # evaluations of "rl" are two rows, not one pooled row
    data.drive = ep.drive_groups(
        [
            dataclasses.replace(s, controller=lab.label)
            for lab in data.labels
            for s in sources[lab.source].series
            if s.controller == lab.controller
        ]
    )


def _episode_figure(data: ReportData, choice: ep.EpisodeChoice) -> ep.EpisodeFigure:
    """Figure 5's data for the chosen episode; what is missing (no scene, no series) is noted."""
    source = data.inputs.evals[choice.source]
    table = data.table
    segments = None
    topic = source.scenes.get((choice.controller, choice.drone_count, choice.episode))
    if topic is None:
        data.notes.append(
            f"Figure 5: no scene recorded for {choice.label} at {choice.drone_count} drones, episode "
            f"{choice.episode} (no topic "
            f"{eval_scene_topic(choice.controller, choice.drone_count, choice.episode)}): "
            "the trajectory panel is left out"
        )
    else:
        try:
            frames, _ = read_scene(source.log_path, topic)
        except ReportInputError as exc:
            data.notes.append(f"Figure 5: the trajectory panel is left out: {exc}")
        else:
            segments = ep.trajectory_segments(frames)
    group = ep.group_series(source.series, choice.controller, choice.drone_count)
    mine = next((s for s in group if s.episode == choice.episode), None)
    if mine is None and source.log is not None:
        data.notes.append(
            f"Figure 5: {source.log_path} holds no series of {choice.label} at {choice.drone_count} drones, "
            f"episode {choice.episode}: the plots show the other episodes only"
        )
    bands = {name: ep.series_band(group, name) for name in FIG5_SERIES} if group else {}
    step_s = ev.control_step_s(table.where(label=choice.label))
    return ep.EpisodeFigure(
        title=f"{choice.label}, {choice.drone_count} drones, episode {choice.episode}",
        segments=segments,
        episode=mine.series if mine else None,
        dt=mine.dt if mine else (group[0].dt if group else 0.1),
        bands=bands,
        sample_to_step=(1.0 / step_s) if step_s else None,
        convergence=ev.convergence_steps(table),
        labels=list(data.labels),
        controller=choice.controller,
    )


def _compute_train(data: ReportData) -> None:
    data.run_curves = [(run, learning_curve(run.name, run.records)) for run in data.inputs.runs]
    groups: dict[str, list[tuple[TrainingRun, LearningCurve]]] = {}
    for run, curve in data.run_curves:
        groups.setdefault(run.group, []).append((run, curve))
    window = smoothing_window(max(curve.steps.size for _, curve in data.run_curves))
    for key, members in groups.items():
        runs = [run for run, _ in members]
        curves = [curve for _, curve in members]
        name = runs[0].name if len(runs) == 1 else f"{key}, {len(runs)} seeds"
        smooth = [smoothed(curve, window) for curve in curves]
        bands = {m: curve_band(smooth, m) for m in CURVE_METRICS} if len(runs) > 1 else {}
        data.curve_groups.append(CurveGroup(name, curves, bands, window))
    data.quality = [q for q in (time_to_quality(run.name, run.evals) for run in data.inputs.runs) if q]
    for run in data.inputs.runs:
        if run.superseded:
            data.notes.append(
                f"{run.name}: {run.superseded} updates of an earlier attempt were superseded by a resume "
                "from an earlier checkpoint and are not shown"
            )
    first = data.inputs.runs[0]
    if first.scene_topics:
        episode = max(first.scene_topics)
        try:
            frames, _ = read_scene(first.scene_topics[episode], train_scene_topic(episode))
        except ReportInputError as exc:
            data.notes.append(f"training episode {episode} of {first.name} is not shown: {exc}")
        else:
            data.train_segments = ep.trajectory_segments(frames)
            data.train_segments_title = f"{first.name}: sampled training episode {episode}"
