"""One run in full (config, manifest, curriculum progress, checkpoints, evaluations) and runs side by side."""

from __future__ import annotations

import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from datetime import datetime
from pathlib import Path
from typing import Any

from herdctl.registry.records import Evaluation, RegistryError, RunRecord, read_evaluations
from herdctl.tracking import RunFolder
from herdctl.tracking.errors import RunFolderError

_LEVEL_CKPT = re.compile(r"level-(\d+)-(.+)\.zip")
_PERIODIC_CKPT = re.compile(r".+_(\d+)_steps\.zip")
_LEVEL_EXTRA = re.compile(r"level_(\d+)")


class Absent:
    """A config key that one of the compared runs does not have."""

    def __repr__(self) -> str:
        return "<absent>"


ABSENT = Absent()


@dataclass(frozen=True)
class Checkpoint:
    """A checkpoint file of a run.

    :param path: the ``.zip`` file.
    :param role: ``level`` (end of a curriculum level), ``periodic``, ``final`` or ``other``.
    :param size_bytes: its size.
    :param modified: when it was written.
    :param level: the curriculum level it ends (1-based), for ``level`` checkpoints.
    :param steps: the agent-steps in its name, for ``periodic`` checkpoints.
    """

    path: Path
    role: str
    size_bytes: int
    modified: datetime
    level: int | None = None
    steps: int | None = None


@dataclass(frozen=True)
class LevelProgress:
    """How a run did at one curriculum level (the manifest's ``extra.level_<k>``)."""

    level: int  # 1-based
    name: str | None
    mastered: bool | None
    success_rate: float | None
    episodes: int | None
    agent_steps: int | None


@dataclass(frozen=True)
class RunDetails:
    """Everything ``herdctl runs show`` prints about a run.

    :param record: the run's registry record.
    :param config: the composed config from ``.hydra/config.yaml`` as a plain mapping, ``None`` if missing.
    :param config_yaml: that file's text.
    :param config_error: why the config could not be read.
    :param levels: progress per curriculum level, in order.
    :param checkpoints: level checkpoints in level order, periodic ones by steps, then the final one.
    :param evaluations: the run's evaluations, oldest first.
    """

    record: RunRecord
    config: dict[str, Any] | None
    config_yaml: str | None
    config_error: str | None
    levels: tuple[LevelProgress, ...]
    checkpoints: tuple[Checkpoint, ...]
    evaluations: tuple[Evaluation, ...]


def run_details(record: RunRecord) -> RunDetails:
    """Read a run's config, checkpoints and evaluations (see :class:`RunDetails`)."""
    config, text, error = _load_config(record)
    return RunDetails(
        record,
        config,
        text,
        error,
        level_progress(record.manifest.extra),
        tuple(list_checkpoints(record.path / "checkpoints")),
        tuple(read_evaluations(record.path)),
    )


def level_progress(extra: Mapping[str, Any]) -> tuple[LevelProgress, ...]:
    """The ``level_<k>`` entries of a manifest's ``extra``, in level order."""
    out = []
    for key, value in extra.items():
        match = _LEVEL_EXTRA.fullmatch(key)
        if not match or not isinstance(value, Mapping):
            continue
        out.append(
            LevelProgress(
                int(match.group(1)),
                _typed(value.get("name"), str),
                _typed(value.get("mastered"), bool),
                _typed(value.get("success_rate"), float),
                _typed(value.get("episodes"), int),
                _typed(value.get("agent_steps"), int),
            )
        )
    return tuple(sorted(out, key=lambda p: p.level))


def list_checkpoints(folder: Path) -> list[Checkpoint]:
    """The ``.zip`` files in a run's ``checkpoints/`` folder, ordered as :class:`RunDetails` says."""
    if not folder.is_dir():
        return []
    found = []
    for path in folder.glob("*.zip"):
        stat = path.stat()
        modified = datetime.fromtimestamp(stat.st_mtime).astimezone()
        if m := _LEVEL_CKPT.fullmatch(path.name):
            found.append(Checkpoint(path, "level", stat.st_size, modified, level=int(m.group(1))))
        elif m := _PERIODIC_CKPT.fullmatch(path.name):
            found.append(Checkpoint(path, "periodic", stat.st_size, modified, steps=int(m.group(1))))
        elif path.name == "final.zip":
            found.append(Checkpoint(path, "final", stat.st_size, modified))
        else:
            found.append(Checkpoint(path, "other", stat.st_size, modified))
    order = {"level": 0, "periodic": 1, "final": 2, "other": 3}
    return sorted(found, key=lambda c: (order[c.role], c.level or 0, c.steps or 0, c.path.name))


# -- comparing runs ------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Comparison:
    """Runs side by side.

    :param records: the runs, in the order asked for.
    :param metrics: ``(label, values)`` rows of key metrics, one value per run (``None``: not recorded).
    :param differences: ``(config key, values)`` for every dotted config key whose value is not the same
        in all runs; :data:`ABSENT` where a run lacks the key.
    :param same: how many config keys all runs share with equal values.
    :param config_errors: per run, why its config could not be read (else ``None``).
    """

    records: tuple[RunRecord, ...]
    metrics: tuple[tuple[str, tuple[Any, ...]], ...]
    differences: tuple[tuple[str, tuple[Any, ...]], ...]
    same: int
    config_errors: tuple[str | None, ...]


def compare_runs(records: Sequence[RunRecord]) -> Comparison:
    """Key metrics and config differences of two or more runs."""
    if len(records) < 2:
        raise RegistryError(f"compare needs at least 2 runs: got {len(records)}")
    loaded = [_load_config(r) for r in records]
    flats = [flatten(cfg) if cfg is not None else {} for cfg, _, _ in loaded]
    keys = sorted(set().union(*flats))
    differences = []
    same = 0
    for key in keys:
        values = tuple(f.get(key, ABSENT) for f in flats)
        if all(v == values[0] and type(v) is type(values[0]) for v in values[1:]):
            same += 1
        else:
            differences.append((key, values))
    return Comparison(
        tuple(records), key_metrics(records), tuple(differences), same, tuple(e for *_, e in loaded)
    )


def key_metrics(records: Sequence[RunRecord]) -> tuple[tuple[str, tuple[Any, ...]], ...]:
    """The metrics ``compare`` shows, one row per metric, one value per run."""

    def mastered(r: RunRecord) -> int | None:
        levels = level_progress(r.manifest.extra)
        return sum(bool(p.mastered) for p in levels) if levels else None

    def rate(r: RunRecord) -> float | None:
        value = r.manifest.extra.get("agent_steps_per_s")
        return float(value) if isinstance(value, int | float) and not isinstance(value, bool) else None

    rows: list[tuple[str, Any]] = [
        ("name", lambda r: r.name),
        ("kind", lambda r: r.kind),
        ("status", lambda r: r.status),
        ("seed", lambda r: r.manifest.seed),
        ("level reached", lambda r: r.level),
        ("levels mastered", mastered),
        ("best effectiveness (8 drones)", lambda r: r.best_effectiveness),
        ("agent-steps", lambda r: r.steps),
        ("agent-steps/s", rate),
        ("wall time", lambda r: r.wall_s),
        ("started", lambda r: r.started),
        ("attempts", lambda r: r.manifest.attempts),
        ("git revision", lambda r: r.manifest.git_revision[:10] + ("+dirty" if r.manifest.git_dirty else "")),
        ("overrides", lambda r: " ".join(r.overrides)),
    ]
    return tuple((label, tuple(get(r) for r in records)) for label, get in rows)


def flatten(config: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    """Dotted keys of a nested mapping (``{"algo": {"n_steps": 64}}`` -> ``{"algo.n_steps": 64}``);
    lists stay whole values."""
    out: dict[str, Any] = {}
    for key, value in config.items():
        dotted = f"{prefix}{key}"
        if isinstance(value, Mapping) and value:
            out.update(flatten(value, dotted + "."))
        else:
            out[dotted] = value
    return out


def _load_config(record: RunRecord) -> tuple[dict[str, Any] | None, str | None, str | None]:
    """(config as a plain mapping, its YAML text, error) of a run."""
    from omegaconf import OmegaConf
    from omegaconf.errors import OmegaConfBaseException

    try:
        run = RunFolder(record.path, record.manifest)
        cfg = run.load_config()
    except RunFolderError as exc:
        return None, None, str(exc)
    text = (run.hydra_dir / "config.yaml").read_text(encoding="utf-8")
    try:
        data = OmegaConf.to_container(cfg, resolve=True)
    except OmegaConfBaseException:  # an interpolation that needs Hydra's runtime: compare it as written
        data = OmegaConf.to_container(cfg, resolve=False)
    return data, text, None  # type: ignore[return-value]


def _typed(value: Any, kind: type) -> Any:
    if kind is float:
        ok = isinstance(value, int | float) and not isinstance(value, bool)
        return float(value) if ok else None
    if kind is int:
        return value if isinstance(value, int) and not isinstance(value, bool) else None
    return value if isinstance(value, kind) else None
