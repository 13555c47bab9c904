"""The runs under a root folder as records: found, filtered, sorted, and named by short ids.

A record is read from a run folder's ``manifest.json`` only (plus ``evals/**/summary.json`` when the
manifest holds no best effectiveness); nothing is loaded from checkpoints or logs, so listing a few thousand
runs stays quick. A run's id is the shortest prefix of its 32-hex-digit ``run_id``, at least
:data:`MIN_ID_LENGTH` digits, that no other run under the same root shares; any prefix that is unique
names the run.
"""

from __future__ import annotations

import fnmatch
import json
import math
import os
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, replace
from datetime import datetime
from pathlib import Path
from typing import Any

from herdctl.errors import HerdctlError
from herdctl.tracking import DEAD, RunFolder, RunManifest, RunStatus, iter_run_dirs
from herdctl.tracking.errors import RunFolderError
from herdctl.tracking.formats import MANIFEST, SUMMARY_JSON, SUMMARY_ROWS, SWEEP_JSON

MIN_ID_LENGTH = 8  # digits of a run id shown, more where two runs share a prefix that long
EVALS_DIR = "evals"  # a training run's evaluations: <run>/evals/<date>/<time>-<controller>/
EVAL_DRONES = 8  # the drone count whose effectiveness ranks runs (the paper's headline figure)
LEARNED_CONTROLLER = "rl"
STATUSES: tuple[str, ...] = (*(s.value for s in RunStatus), DEAD)
SORT_KEYS: tuple[str, ...] = ("started", "steps", "level", "effectiveness")
_HEX = set("0123456789abcdef")


class RegistryError(HerdctlError):
    """A run id that names no run or several, or a filter or sort key that is not allowed."""


@dataclass(frozen=True)
class Evaluation:
    """One evaluation folder's ``summary.json`` (written by ``herdctl eval``).

    :param path: the evaluation folder.
    :param controller: the controller evaluated (``rl``, ``cbf``, ...), ``None`` if the summary omits it.
    :param rows: one mapping per controller and drone count: ``drone_count``, ``episodes``,
        ``effectiveness_mean``, ``effectiveness_median``, ``collisions``, ...
    :param started_at: the evaluation's start (ISO 8601) from its manifest, if it has one.
    :param status: its effective status from its manifest, if it has one.
    :param error: why the summary could not be read (then ``rows`` is empty).
    """

    path: Path
    controller: str | None
    rows: tuple[dict[str, Any], ...]
    started_at: str | None = None
    status: str | None = None
    error: str | None = None

    def effectiveness(self, drone_count: int = EVAL_DRONES) -> float | None:
        """Mean effectiveness at ``drone_count`` drones of the evaluated controller, or ``None``."""
        for row in self.rows:
            if row.get("drone_count") == drone_count and _is_number(row.get("effectiveness_mean")):
                return float(row["effectiveness_mean"])
        return None

    @property
    def drone_counts(self) -> tuple[int, ...]:
        """The drone counts evaluated, ascending."""
        return tuple(sorted({int(r["drone_count"]) for r in self.rows if _is_number(r.get("drone_count"))}))


@dataclass(frozen=True)
class RunRecord:
    """What the registry knows about one run without opening more than its manifest.

    :param path: the run folder.
    :param manifest: its manifest.
    :param status: the effective status: ``running``, ``completed``, ``failed``, ``interrupted`` or
        ``dead`` (marked running by a process that is gone).
    :param best_effectiveness: the best evaluated mean effectiveness at 8 drones, ``None`` if unevaluated.
    :param short_id: the shortest unique prefix of the run id among the runs scanned with it.
    """

    path: Path
    manifest: RunManifest
    status: str
    best_effectiveness: float | None
    short_id: str

    @property
    def run_id(self) -> str:
        return self.manifest.run_id

    @property
    def name(self) -> str:
        return self.manifest.name

    @property
    def kind(self) -> str:
        return self.manifest.kind

    @property
    def level(self) -> int | None:
        """The curriculum level reached, counted from 1 as the README and the logs do (``None``: none)."""
        return None if self.manifest.level is None else self.manifest.level + 1

    @property
    def level_name(self) -> str | None:
        return self.manifest.level_name

    @property
    def steps(self) -> int | None:
        """Agent-steps trained (the manifest's ``timesteps``)."""
        return self.manifest.timesteps

    @property
    def started(self) -> datetime:
        return datetime.fromisoformat(self.manifest.started_at)

    @property
    def overrides(self) -> tuple[str, ...]:
        return self.manifest.overrides

    @property
    def sweep(self) -> Path | None:
        """The sweep folder the run is a job of (its parent holds ``sweep.json``), else ``None``."""
        return self.path.parent if (self.path.parent / SWEEP_JSON).is_file() else None

    @property
    def wall_s(self) -> float | None:
        """Seconds the run has taken: the trainer's own figure (``extra.wall_s``) if recorded, else start
        to end; for a run still going, start to now; for a dead one, start to its last manifest write."""
        m = self.manifest
        if _is_number(m.extra.get("wall_s")):
            return float(m.extra["wall_s"])
        if m.duration_s is not None:
            return m.duration_s
        end = datetime.now().astimezone() if self.status == RunStatus.RUNNING.value else None
        end = end or datetime.fromisoformat(m.updated_at)
        return max(0.0, (end - self.started).total_seconds())


@dataclass(frozen=True)
class Scan:
    """The runs found under a root, and the folders that could not be read.

    :param root: the folder scanned.
    :param records: one per readable run, in folder order.
    :param problems: ``"<folder>: <why>"`` for each run folder whose manifest is damaged.
    """

    root: Path
    records: tuple[RunRecord, ...]
    problems: tuple[str, ...] = ()


def scan_runs(root: str | Path = "runs") -> Scan:
    """Every run under ``root`` (a folder holding ``manifest.json``), with short ids; a missing root is
    an empty scan. Damaged manifests are reported in :attr:`Scan.problems`, never raised."""
    root = Path(root)
    found: list[RunRecord] = []
    problems: list[str] = []
    for folder in iter_run_dirs(root):
        try:
            run = RunFolder.open(folder)
        except RunFolderError as exc:
            problems.append(f"{folder}: {exc}")
            continue
        found.append(
            RunRecord(
                folder, run.manifest, run.effective_status, best_effectiveness(run.manifest, folder), ""
            )
        )
    ids = short_ids([r.run_id for r in found])
    return Scan(root, tuple(replace(r, short_id=ids[r.run_id]) for r in found), tuple(problems))


def short_ids(run_ids: Iterable[str], min_length: int = MIN_ID_LENGTH) -> dict[str, str]:
    """For each run id, its shortest prefix of at least ``min_length`` digits that no other id starts with."""
    ids = sorted(set(run_ids))
    out: dict[str, str] = {}
    for i, rid in enumerate(ids):
        common = 0
        for neighbour in ids[max(0, i - 1) : i] + ids[i + 1 : i + 2]:  # sorted: only neighbours matter
            common = max(common, len(os.path.commonprefix([rid, neighbour])))
        out[rid] = rid[: max(min_length, common + 1)]
    return out


# -- best effectiveness --------------------------------------------------------------------------------------
def best_effectiveness(manifest: RunManifest, folder: Path) -> float | None:
    """The run's best evaluated mean effectiveness at 8 drones.

    The manifest's ``extra.best_effectiveness`` (kept by ``herdctl eval``) if present; else the best over
    the learned policy's evaluations in ``<run>/evals/``; for an evaluation run (a baseline's folder), its
    own ``summary.json``.
    """
    recorded = manifest.extra.get("best_effectiveness")
    if _is_number(recorded):
        return float(recorded)
    if manifest.kind == "eval":
        own = read_evaluation(folder) if (folder / SUMMARY_JSON).is_file() else None
        return None if own is None else own.effectiveness()
    scores = [
        e.effectiveness()
        for e in read_evaluations(folder)
        if e.controller in (None, LEARNED_CONTROLLER) and e.effectiveness() is not None
    ]
    return max(scores) if scores else None  # type: ignore[type-var]


def read_evaluations(run_dir: Path) -> list[Evaluation]:
    """The evaluations in ``<run_dir>/evals/`` (any depth), oldest first."""
    evals_dir = Path(run_dir) / EVALS_DIR
    if not evals_dir.is_dir():
        return []
    found = [read_evaluation(p.parent) for p in evals_dir.rglob(SUMMARY_JSON)]
    return sorted(found, key=lambda e: (e.started_at or "", str(e.path)))


def read_evaluation(folder: Path) -> Evaluation:
    """One evaluation folder; a damaged ``summary.json`` gives an :class:`Evaluation` with ``error`` set."""
    started = status = None
    try:
        run = RunFolder.open(folder)
        started, status = run.manifest.started_at, run.effective_status
    except RunFolderError:
        pass  # an evaluation written without a manifest still has its summary
    path = folder / SUMMARY_JSON
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
        rows = data[SUMMARY_ROWS]
        if not isinstance(rows, list) or not all(isinstance(r, dict) for r in rows):
            raise TypeError("'rows' is not a list of objects")
    except (OSError, UnicodeDecodeError, json.JSONDecodeError, KeyError, TypeError) as exc:
        detail = f"missing key {exc}" if isinstance(exc, KeyError) else str(exc)
        return Evaluation(folder, None, (), started, status, f"unreadable {path}: {detail}")
    controller = data.get("controller")
    return Evaluation(
        folder, controller if isinstance(controller, str) else None, tuple(rows), started, status
    )


# -- choosing runs -----------------------------------------------------------------------------------------
def list_runs(
    root: str | Path = "runs",
    *,
    status: str | None = None,
    name: str | None = None,
    kind: str | None = None,
    sort: str = "started",
) -> tuple[Scan, list[RunRecord]]:
    """``herdctl runs``: the scan of ``root`` and its runs that match the filters, sorted by ``sort``
    (see :func:`filter_runs` and :func:`sort_runs`)."""
    if sort not in SORT_KEYS:  # refused before the scan, which may take a while on a large root
        raise RegistryError(f"--sort {sort!r} is unknown: allowed {', '.join(SORT_KEYS)}")
    scan = scan_runs(root)
    return scan, sort_runs(filter_runs(scan.records, status=status, name=name, kind=kind), sort)


def filter_runs(
    records: Iterable[RunRecord],
    *,
    status: str | None = None,
    name: str | None = None,
    kind: str | None = None,
) -> list[RunRecord]:
    """The records that match every filter given.

    :param status: an effective status (see :data:`STATUSES`).
    :param name: a run name or a shell pattern (``smoke*``, ``paper-?``).
    :param kind: ``train``, ``eval``, ...
    """
    if status is not None and status not in STATUSES:
        raise RegistryError(f"--status {status!r} is unknown: allowed {', '.join(STATUSES)}")
    out = []
    for r in records:
        if status is not None and r.status != status:
            continue
        if name is not None and not fnmatch.fnmatchcase(r.name, name):
            continue
        if kind is not None and r.kind != kind:
            continue
        out.append(r)
    return out


def sort_runs(records: Iterable[RunRecord], key: str = "started") -> list[RunRecord]:
    """Newest first (``started``), or most agent-steps, highest level, best effectiveness first; runs
    without a value go last, and ties go newest first."""
    if key not in SORT_KEYS:
        raise RegistryError(f"--sort {key!r} is unknown: allowed {', '.join(SORT_KEYS)}")
    by_start = sorted(records, key=lambda r: r.started, reverse=True)
    if key == "started":
        return by_start
    value = {
        "steps": lambda r: r.steps,
        "level": lambda r: r.level,
        "effectiveness": lambda r: r.best_effectiveness,
    }[key]
    # sorted() is stable: among equal values the newest-first order stays.
    return sorted(by_start, key=lambda r: (value(r) is None, -(value(r) or 0)))


def resolve_run(scan: Scan, query: str) -> RunRecord:
    """The run that ``query`` names: a unique prefix of a run id, or the path of a run folder.

    :raises RegistryError: no run or several match; the message lists the candidates.
    """
    text = query.strip()
    path = Path(text)
    if (path / MANIFEST).is_file():
        resolved = path.resolve()
        for r in scan.records:
            if r.path.resolve() == resolved:
                return r
        return scan_single(path)
    prefix = text.lower()
    if not prefix or not set(prefix) <= _HEX:
        raise RegistryError(
            f"run id {query!r} is not valid: allowed a prefix of a run id (hexadecimal digits 0-9, a-f, "
            f"as `herdctl runs` shows) or the path of a run folder"
        )
    matches = [r for r in scan.records if r.run_id.startswith(prefix)]
    if len(matches) == 1:
        return matches[0]
    if not matches:
        if not scan.records:
            raise RegistryError(
                f"no run with id {query!r}: there are no runs under {scan.root} (pass --root, or train one)"
            )
        newest = sort_runs(scan.records)[:5]
        more = f" and {len(scan.records) - 5} more" if len(scan.records) > 5 else ""
        raise RegistryError(
            f"no run with id {query!r} under {scan.root}: candidates {_describe(newest)}{more}"
        )
    ids = short_ids([r.run_id for r in matches], min_length=len(prefix) + 1)
    listed = _describe(sort_runs(matches), ids)
    raise RegistryError(
        f"run id {query!r} is ambiguous under {scan.root}: it matches {len(matches)} runs: {listed}; "
        "type more of the id"
    )


def resolve_runs(scan: Scan, queries: Sequence[str]) -> list[RunRecord]:
    """:func:`resolve_run` for each query, refusing the same run twice."""
    records = [resolve_run(scan, q) for q in queries]
    seen: dict[str, str] = {}
    for q, r in zip(queries, records, strict=True):
        if r.run_id in seen:
            raise RegistryError(
                f"{seen[r.run_id]!r} and {q!r} name the same run {r.short_id}: give each once"
            )
        seen[r.run_id] = q
    return records


def scan_single(path: Path) -> RunRecord:
    """A record for one run folder outside the scanned root."""
    run = RunFolder.open(path)
    m = run.manifest
    return RunRecord(path, m, run.effective_status, best_effectiveness(m, path), m.run_id[:MIN_ID_LENGTH])


def latest_runs(
    scan: Scan,
    count: int = 1,
    *,
    status: str | None = None,
    name: str | None = None,
    kind: str | None = None,
) -> list[RunRecord]:
    """The ``count`` newest runs that match the filters (see :func:`filter_runs`).

    :raises RegistryError: ``count`` < 1, or no run matches (the message says which filters were used).
    """
    if count < 1:
        raise RegistryError(f"-n {count} is out of range: allowed >= 1")
    chosen = sort_runs(filter_runs(scan.records, status=status, name=name, kind=kind))[:count]
    if not chosen:
        given = [f"--{k} {v}" for k, v in (("status", status), ("name", name), ("kind", kind)) if v]
        which = f" matching {' '.join(given)}" if given else ""
        raise RegistryError(f"no run under {scan.root}{which} (`herdctl runs --root {scan.root}` lists them)")
    return chosen


def _describe(records: Sequence[RunRecord], ids: dict[str, str] | None = None) -> str:
    return ", ".join(
        f"{(ids or {}).get(r.run_id, r.short_id)} ({r.name}, {r.started:%Y-%m-%d %H:%M:%S})" for r in records
    )


def _is_number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)
