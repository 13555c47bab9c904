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
:attr:`~herdctl.report.logs.LogFile.problem` (:mod:`herdctl.report.logs`); a run or evaluation with nothing in
it raises :class:`EmptyInputError`. An evaluation folder is read by :mod:`herdctl.report.eval_folder`.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

from herdctl.report.errors import EmptyInputError, ReportInputError
from herdctl.report.eval_folder import EvalSource, load_eval_source
from herdctl.report.logs import LogFile, log_topics, read_messages
from herdctl.report.train_data import group_key, merge_attempts
from herdctl.tracking import RunFolder, RunManifest, flatten_metrics
from herdctl.tracking.errors import TrackingError
from herdctl.tracking.formats import (
    EPISODES_CSV,
    MANIFEST,
    SWEEP_JOBS,
    SWEEP_JSON,
    TRAIN_EVAL,
    TRAIN_METRICS,
    parse_train_log_name,
    parse_train_scene_topic,
)

FolderKind = Literal["train", "eval", "sweep"]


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
