"""Reading the report's inputs: training runs, evaluation folders and sweeps, damaged ones included.

Only files are read, nothing is re-run:

- a training run ``runs/<date>/<time>-<name>/``: ``manifest.json`` and ``logs/train.mcap`` (plus
  ``logs/train-<n>.mcap`` for each resume, read in attempt order), topic ``/train/metrics``, the periodic
  evaluations on ``/train/eval`` (``train.eval``) and the sampled episodes on ``/train/episodes/<n>/scene``;
- an evaluation folder: ``manifest.json`` (kind ``eval``), ``episodes.csv``, ``summary.json`` and
  ``logs/eval.mcap`` with ``/eval/episodes`` (per-episode series at 10 Hz) and
  ``/eval/scenes/<controller>/<drone_count>/<episode>``;
- a sweep folder ``runs/sweeps/<date>/<time>-<name>/``: ``sweep.json`` and its jobs' run folders.

An MCAP file cut short (the writing process was killed) is read up to its last whole chunk and listed in
:attr:`LogFile.problem`; a run or evaluation with nothing in it raises :class:`EmptyInputError`.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal, NamedTuple

import numpy as np
from mcap.exceptions import McapError
from mcap.reader import SeekingReader

from herdctl.report.errors import EmptyInputError, ReportInputError
from herdctl.report.table import EpisodeTable, read_episodes_csv
from herdctl.report.train_data import group_key, merge_attempts
from herdctl.tracking import (
    LoggedMessage,
    McapLogReader,
    RunFolder,
    RunManifest,
    flatten_metrics,
    scene_positions,
)
from herdctl.tracking.errors import TrackingError
from herdctl.tracking.formats import (
    EPISODES_CSV,
    EVAL_EPISODES,
    EVAL_LOG,
    MANIFEST,
    SUMMARY_JSON,
    SUMMARY_ROWS,
    SWEEP_JOBS,
    SWEEP_JSON,
    TRAIN_EVAL,
    TRAIN_METRICS,
    parse_eval_scene_topic,
    parse_train_log_name,
    parse_train_scene_topic,
)
from herdctl.tracking.mcap_reader import MCAP_MAGIC

_SUMMARY_ERRORS = (McapError, ValueError, KeyError, IndexError, EOFError, RuntimeError, OSError)

FolderKind = Literal["train", "eval", "sweep"]


class LogFile(NamedTuple):
    """How an MCAP file read.

    :param path: the file.
    :param complete: whether it was whole; ``False``: cut short, read up to its last whole chunk.
    :param problem: why it is incomplete (names the file and the byte), else ``None``.
    :param messages: messages recovered from it (of the topics the report read).
    """

    path: Path
    complete: bool
    problem: str | None
    messages: int


def read_messages(path: Path, topics: str | Sequence[str]) -> tuple[list[LoggedMessage], LogFile]:
    """The messages of ``topics`` in ``path`` and how the file read; a damaged file gives what it holds."""
    try:
        reader = McapLogReader(path)
        messages = reader.read(topics)
    except TrackingError as exc:
        raise ReportInputError(f"cannot read {path}: {exc}") from exc
    return messages, LogFile(path, bool(reader.complete), reader.problem, len(messages))


def log_topics(path: Path) -> dict[str, int]:
    """Messages per topic: from the file's summary when it is whole, else by reading what it holds."""
    with open(path, "rb") as fh:
        fh.seek(0, 2)
        size = fh.tell()
        summary = None
        if size >= 2 * len(MCAP_MAGIC):
            fh.seek(-len(MCAP_MAGIC), 2)
            if fh.read(len(MCAP_MAGIC)) == MCAP_MAGIC:
                fh.seek(0)
                try:
                    summary = SeekingReader(fh).get_summary()
                except _SUMMARY_ERRORS:
                    summary = None
    if summary is not None and summary.statistics is not None:
        counts = summary.statistics.channel_message_counts
        return {ch.topic: counts.get(cid, 0) for cid, ch in summary.channels.items()}
    try:
        return McapLogReader(path).topic_counts()
    except TrackingError as exc:
        raise ReportInputError(f"cannot read {path}: {exc}") from exc


class SceneFrames(NamedTuple):
    """An episode's recorded positions.

    :param times: ``(T,)`` seconds since the first frame.
    :param drones: ``(T, D, 2)`` drone positions, m.
    :param cows: ``(T, C, 2)`` cow positions, m.
    """

    times: np.ndarray
    drones: np.ndarray
    cows: np.ndarray


def scene_frames(messages: Sequence[LoggedMessage], source: str = "scene") -> SceneFrames:
    """Stack ``foxglove.SceneUpdate`` messages of one episode into arrays.

    :raises ReportInputError: no messages, or frames with differing numbers of drones or cows.
    """
    if not messages:
        raise ReportInputError(f"{source} has no scene messages")
    positions = [scene_positions(m.data) for m in messages]
    shapes = {(p.drones.shape, p.cows.shape) for p in positions}
    if len(shapes) > 1:
        raise ReportInputError(
            f"{source} mixes frames of different sizes {sorted(shapes)}: expected one drone and cow count"
        )
    times = np.array([m.log_time_ns for m in messages], dtype=float) / 1e9
    return SceneFrames(
        times - times[0],
        np.stack([p.drones for p in positions]),
        np.stack([p.cows for p in positions]),
    )


def read_scene(path: Path, topic: str) -> tuple[SceneFrames, LogFile]:
    """The frames of one scene topic."""
    messages, log = read_messages(path, topic)
    try:
        return scene_frames(messages, f"{path} topic {topic}"), log
    except TrackingError as exc:
        raise ReportInputError(f"{path} topic {topic}: {exc}") from exc


# -- training runs ---------------------------------------------------------------------------------------


@dataclass
class TrainingRun:
    """A training run's manifest and its merged metrics history.

    :param path: the run folder.
    :param manifest: its manifest.
    :param records: flat ``/train/metrics`` records over all attempts (superseded ones dropped).
    :param logs: how each ``train*.mcap`` read, in attempt order.
    :param superseded: records of earlier attempts dropped because a resume restarted before them.
    :param scene_topics: sampled episode number ``n`` -> the log file holding ``/train/episodes/<n>/scene``.
    :param evals: flat ``/train/eval`` records over all attempts (superseded ones dropped; none if the run
        had ``train.eval`` off).
    """

    path: Path
    manifest: RunManifest
    records: list[dict[str, Any]]
    logs: list[LogFile]
    superseded: int = 0
    scene_topics: dict[int, Path] = field(default_factory=dict)
    evals: list[dict[str, Any]] = field(default_factory=list)

    @property
    def name(self) -> str:
        """The run's folder name; a sweep job's (``0``, ``1``, ...) with its sweep's: ``<sweep>/0``."""
        return f"{self.path.parent.name}/{self.path.name}" if self.path.name.isdigit() else self.path.name

    @property
    def group(self) -> str:
        """Runs of one group differ only in their seed (:func:`herdctl.report.train_data.group_key`)."""
        return group_key(self.manifest.overrides)


def attempt_logs(logs_dir: Path) -> list[Path]:
    """``train.mcap`` then ``train-2.mcap``, ``train-3.mcap``, ...: the run's logs in attempt order."""
    found = []
    for path in logs_dir.glob("train*.mcap") if logs_dir.is_dir() else ():
        attempt = parse_train_log_name(path.name)
        if attempt is not None:
            found.append((attempt, path))
    return [p for _, p in sorted(found)]


def load_training_run(path: str | Path) -> TrainingRun:
    """Read a training run folder.

    :raises ReportInputError: not a run folder (no manifest), or a damaged manifest.
    :raises EmptyInputError: no ``logs/train*.mcap``, or no metrics in any of them.
    """
    folder = Path(path)
    try:
        run = RunFolder.open(folder)
    except TrackingError as exc:
        raise ReportInputError(str(exc)) from exc
    paths = attempt_logs(run.logs_dir)
    if not paths:
        raise EmptyInputError(
            f"training run {folder} has no log: expected {run.logs_dir}/train.mcap "
            f"(status {run.effective_status}; did the run start training?)"
        )
    attempts: list[list[dict[str, Any]]] = []
    eval_attempts: list[list[dict[str, Any]]] = []
    logs: list[LogFile] = []
    scenes: dict[int, Path] = {}
    for log_path in paths:
        messages, log = read_messages(log_path, (TRAIN_METRICS, TRAIN_EVAL))
        dicts = [m for m in messages if isinstance(m.data, dict)]
        attempts.append([flatten_metrics(m.data) for m in dicts if m.topic == TRAIN_METRICS])
        eval_attempts.append([flatten_metrics(m.data) for m in dicts if m.topic == TRAIN_EVAL])
        logs.append(log)
        for topic in log_topics(log_path):
            episode = parse_train_scene_topic(topic)
            if episode is not None:
                scenes[episode] = log_path
    records, superseded = merge_attempts(attempts)
    if not records:
        why = "; ".join(log.problem or f"{log.path} holds no {TRAIN_METRICS} messages" for log in logs)
        raise EmptyInputError(
            f"training run {folder} has no training metrics to report ({why}): "
            f"a run logs one {TRAIN_METRICS} message per PPO update once training starts"
        )
    evals, _ = merge_attempts(eval_attempts)
    return TrainingRun(folder, run.manifest, records, logs, superseded, scenes, evals)


# -- evaluation folders ----------------------------------------------------------------------------------


@dataclass(frozen=True)
class EpisodeSeries:
    """One evaluated episode's series from ``/eval/episodes``.

    :param controller: the controller's name.
    :param drone_count: drones flying.
    :param episode: the scenario id.
    :param dt: seconds per sample (10 Hz: 0.1).
    :param steps: control steps the episode lasted.
    :param ending: how it ended (``collision``, ``time_limit``, ...).
    :param series: name -> ``(S,)`` samples; NaN for nulls.
    :param goal: task=drive: the goal paddock (``x``, ``y``, ``radius``, m) and the episode's goal metrics;
        ``None`` without one (and in logs written before the drive task).
    """

    controller: str
    drone_count: int
    episode: int
    dt: float
    steps: int
    ending: str
    series: dict[str, np.ndarray]
    goal: dict[str, Any] | None = None


def episode_series(data: Any, source: str) -> EpisodeSeries:
    """Check and convert one decoded ``/eval/episodes`` message."""
    if not isinstance(data, dict):
        raise ReportInputError(f"{source}: an /eval/episodes message must be a JSON object, got {data!r:.60}")
    required = ("controller", "drone_count", "episode", "dt", "steps", "ending", "series")
    missing = [k for k in required if k not in data]
    if missing:
        raise ReportInputError(f"{source}: an /eval/episodes message lacks {', '.join(missing)}")
    series = data["series"]
    if not isinstance(series, dict):
        raise ReportInputError(f"{source}: 'series' must map names to lists, got {type(series).__name__}")
    dt = data["dt"]
    if not isinstance(dt, (int, float)) or isinstance(dt, bool) or not dt > 0:
        raise ReportInputError(f"{source}: 'dt' is {dt!r}: expected seconds per sample > 0")
    return EpisodeSeries(
        controller=str(data["controller"]),
        drone_count=int(data["drone_count"]),
        episode=int(data["episode"]),
        dt=float(dt),
        steps=int(data["steps"]),
        ending=str(data["ending"]),
        series={str(k): np.array(v, dtype=float) for k, v in series.items() if isinstance(v, list)},
        goal=data.get("goal") if isinstance(data.get("goal"), dict) else None,
    )


SceneKey = tuple[str, int, int]  # controller, drone count, episode


@dataclass
class EvalSource:
    """An evaluation folder.

    :param path: the folder.
    :param manifest: its manifest (``None`` if it has none).
    :param table: ``episodes.csv``.
    :param summary: the rows of ``summary.json`` (empty if absent).
    :param log: how ``logs/eval.mcap`` read (``None`` if absent).
    :param series: the ``/eval/episodes`` messages recovered.
    :param scenes: scene topics by (controller, drone count, episode).
    :param notes: what the report should say about this folder (missing files, disagreements).
    """

    path: Path
    manifest: RunManifest | None
    table: EpisodeTable
    summary: list[dict[str, Any]]
    log: LogFile | None
    series: list[EpisodeSeries]
    scenes: dict[SceneKey, str]
    notes: list[str] = field(default_factory=list)

    @property
    def name(self) -> str:
        """The folder's name."""
        return self.path.name

    @property
    def scenario_seed(self) -> int | None:
        """The seed of the evaluated scenarios (manifest ``extra.seed``), if recorded."""
        seed = self.manifest.extra.get("seed") if self.manifest else None
        return seed if isinstance(seed, int) and not isinstance(seed, bool) else None

    @property
    def log_path(self) -> Path:
        """``logs/eval.mcap``."""
        return self.path / "logs" / EVAL_LOG


def _check_unique_episodes(table: EpisodeTable, path: Path) -> None:
    seen: set[tuple[Any, ...]] = set()
    columns = (table["controller"].tolist(), table["drone_count"].tolist(), table["episode"].tolist())
    for key in zip(*columns, strict=True):
        if key in seen:
            raise ReportInputError(
                f"{path}/episodes.csv lists controller {key[0]}, {key[1]} drones, episode {key[2]} twice: "
                "expected one row per controller, drone count and episode"
            )
        seen.add(key)


def _summary_notes(summary: list[dict[str, Any]], table: EpisodeTable, path: Path) -> list[str]:
    notes = []
    for row in summary:
        try:
            group = table.where(controller=row["controller"], drone_count=row["drone_count"])
        except KeyError:
            continue
        expected = (row.get("episodes"), row.get("collisions"))
        found = (len(group), int(group["collided"].sum()))
        if expected != found:
            notes.append(
                f"{path}/summary.json says {expected[0]} episodes and {expected[1]} collisions for "
                f"{row['controller']} at {row['drone_count']} drones, episodes.csv holds {found[0]} and "
                f"{found[1]}: the report uses episodes.csv"
            )
    return notes


def load_eval_source(path: str | Path) -> EvalSource:
    """Read an evaluation folder.

    :raises ReportInputError: a damaged manifest, table or log.
    :raises EmptyInputError: no ``episodes.csv``, or one without rows.
    """
    folder = Path(path)
    manifest = None
    notes: list[str] = []
    if (folder / MANIFEST).is_file():
        try:
            manifest = RunFolder.open(folder).manifest
        except TrackingError as exc:
            raise ReportInputError(str(exc)) from exc
    else:
        notes.append(f"{folder} has no manifest.json: its controller, seed and checkpoint are unknown")
    csv_path = folder / EPISODES_CSV
    if not csv_path.is_file():
        status = f" (status {manifest.status.value})" if manifest else ""
        raise EmptyInputError(
            f"evaluation folder {folder}{status} has no episodes.csv: an evaluation writes one row per "
            "episode there when its episodes finish"
        )
    table = read_episodes_csv(csv_path)
    _check_unique_episodes(table, folder)
    summary: list[dict[str, Any]] = []
    summary_path = folder / SUMMARY_JSON
    if summary_path.is_file():
        try:
            rows = json.loads(summary_path.read_text(encoding="utf-8")).get(SUMMARY_ROWS, [])
        except (ValueError, AttributeError, OSError) as exc:
            raise ReportInputError(f'damaged {summary_path}: expected {{"rows": [...]}} ({exc})') from exc
        summary = [r for r in rows if isinstance(r, dict)]
        notes.extend(_summary_notes(summary, table, folder))
    source = EvalSource(folder, manifest, table, summary, None, [], {}, notes)
    if source.log_path.is_file():
        messages, log = read_messages(source.log_path, EVAL_EPISODES)
        where = f"{source.log_path} topic {EVAL_EPISODES}"
        source.series = [episode_series(m.data, where) for m in messages]
        source.log = log
        for topic in log_topics(source.log_path):
            key = parse_eval_scene_topic(topic)
            if key is not None:
                source.scenes[key] = topic
        if len(source.series) != len(table):
            notes.append(
                f"{source.log_path} holds {len(source.series)} episode series for {len(table)} rows of "
                "episodes.csv: the per-episode plots use those recovered"
            )
    else:
        notes.append(f"{folder} has no logs/eval.mcap: figures that need per-step series are left out")
    return source


# -- sweeps and dispatch ---------------------------------------------------------------------------------


def folder_kind(path: str | Path) -> FolderKind:
    """What a folder given to the report is: a sweep (``sweep.json``), an evaluation (a manifest of kind
    ``eval``, or ``episodes.csv``) or a training run (a manifest of kind ``train``).

    :raises ReportInputError: the path is missing, not a folder, or none of these.
    """
    folder = Path(path)
    if not folder.exists():
        raise ReportInputError(f"no folder at {folder}: the path does not exist")
    if not folder.is_dir():
        raise ReportInputError(f"{folder} is a file: give a run, evaluation or sweep folder")
    if (folder / SWEEP_JSON).is_file():
        return "sweep"
    if (folder / MANIFEST).is_file():
        try:
            kind = RunFolder.open(folder).manifest.kind
        except TrackingError as exc:
            raise ReportInputError(str(exc)) from exc
        if kind in ("train", "eval"):
            return kind  # type: ignore[return-value]
        raise ReportInputError(f"{folder} is a run of kind {kind!r}: the report reads kinds train and eval")
    if (folder / EPISODES_CSV).is_file():
        return "eval"
    what = "it is empty" if not any(folder.iterdir()) else "it holds none of them"
    raise EmptyInputError(
        f"{folder} is not a run, evaluation or sweep folder: expected manifest.json, episodes.csv or "
        f"sweep.json, and {what}"
    )


def _job_dir(sweep: Path, index: int, job: dict[str, Any]) -> Path:
    run_dir = job.get("run_dir")
    candidates = [Path(run_dir), sweep / Path(run_dir).name] if isinstance(run_dir, str) else []
    candidates.append(sweep / str(index))
    return next((c for c in candidates if c.is_dir()), candidates[0])


def load_sweep(path: str | Path) -> tuple[list[TrainingRun], list[str]]:
    """The training runs of a sweep, and notes on the jobs left out (failed, empty or missing).

    :raises ReportInputError: a damaged ``sweep.json``.
    :raises EmptyInputError: no job has metrics to report.
    """
    folder = Path(path)
    index_path = folder / SWEEP_JSON
    try:
        jobs = json.loads(index_path.read_text(encoding="utf-8"))[SWEEP_JOBS]
        if not isinstance(jobs, list):
            raise TypeError(f"'jobs' is a {type(jobs).__name__}")
    except (ValueError, KeyError, TypeError, OSError) as exc:
        raise ReportInputError(f'damaged {index_path}: expected {{"jobs": [...]}} ({exc})') from exc
    runs: list[TrainingRun] = []
    notes: list[str] = []
    for i, job in enumerate(jobs):
        job = job if isinstance(job, dict) else {}
        label = f"sweep job {i} ({' '.join(job.get('overrides') or []) or 'no overrides'})"
        if job.get("status") == "failed":
            notes.append(f"{label} failed: {job.get('error') or 'no error recorded'}")
        try:
            runs.append(load_training_run(_job_dir(folder, i, job)))
        except ReportInputError as exc:
            notes.append(f"{label} left out: {exc}")
    if not runs:
        raise EmptyInputError(f"sweep {folder} has no job with training metrics: " + "; ".join(notes))
    return runs, notes


@dataclass
class Inputs:
    """Everything a report reads.

    :param runs: training runs (from run folders and sweeps), in the order given.
    :param evals: evaluation folders, in the order given.
    :param notes: what was left out or disagreed, for the report to say.
    """

    runs: list[TrainingRun] = field(default_factory=list)
    evals: list[EvalSource] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)

    @property
    def logs(self) -> list[LogFile]:
        """Every MCAP file read."""
        logs = [log for run in self.runs for log in run.logs]
        return logs + [s.log for s in self.evals if s.log is not None]


def load_inputs(folders: Sequence[str | Path]) -> Inputs:
    """Read every folder given to the report (see the module docstring for what each holds).

    :raises ReportInputError: no folders, or a folder that is missing, empty, of an unknown kind or damaged.
    """
    if not folders:
        raise ReportInputError("no folders given: pass run, evaluation or sweep folders to report on")
    inputs = Inputs()
    seen: set[Path] = set()
    for folder in folders:
        resolved = Path(folder).resolve()
        if resolved in seen:
            continue
        seen.add(resolved)
        kind = folder_kind(folder)
        if kind == "sweep":
            runs, notes = load_sweep(folder)
            inputs.runs.extend(runs)
            inputs.notes.extend(notes)
        elif kind == "eval":
            source = load_eval_source(folder)
            inputs.evals.append(source)
            inputs.notes.extend(source.notes)
        else:
            inputs.runs.append(load_training_run(folder))
    return inputs
