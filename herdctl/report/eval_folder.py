"""Reading an evaluation folder for the report: ``manifest.json`` (kind ``eval``), ``episodes.csv``,
``summary.json`` and ``logs/eval.mcap`` with ``/eval/episodes`` (per-episode series at 10 Hz) and
``/eval/scenes/<controller>/<drone_count>/<episode>``. Disagreements and missing files become notes.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from herdctl.report.errors import EmptyInputError, ReportInputError
from herdctl.report.logs import LogFile, log_topics, read_messages
from herdctl.report.table import EpisodeTable, read_episodes_csv
from herdctl.tracking import RunFolder, RunManifest
from herdctl.tracking.errors import TrackingError
from herdctl.tracking.formats import (
    EPISODES_CSV,
    EVAL_EPISODES,
    EVAL_LOG,
    MANIFEST,
    SUMMARY_JSON,
    SUMMARY_ROWS,
    parse_eval_scene_topic,
)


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
