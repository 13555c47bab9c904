"""A run's manifest (``manifest.json``): who ran what, from which revision, with which seed, and how it
ended (:class:`RunManifest`), checked when read back; :func:`new_manifest` makes a new run's from this
process. The folder that holds it is :class:`herdctl.tracking.run_folder.RunFolder`."""

from __future__ import annotations

import dataclasses
import json
import os
import platform
import sys
import uuid
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from datetime import datetime
from enum import StrEnum
from pathlib import Path
from typing import Any

from herdctl._version import __version__
from herdctl.tracking.errors import RunFolderError
from herdctl.tracking.git import git_revision
from herdctl.tracking.process import ProcessIdentity, current_process

# Version of the manifest layout; a manifest from a newer herdctl is refused rather than misread.
MANIFEST_FORMAT = 1


class RunStatus(StrEnum):
    """How a run stands: ``running`` until it ends as one of the three terminal states."""

    RUNNING = "running"
    COMPLETED = "completed"
    FAILED = "failed"
    INTERRUPTED = "interrupted"

    @property
    def terminal(self) -> bool:
        """Whether the run has ended."""
        return self is not RunStatus.RUNNING


def local_now() -> datetime:
    """Now, in the local time zone (a manifest's times carry their offset)."""
    return datetime.now().astimezone()


def iso(moment: datetime) -> str:
    """``moment`` as a manifest writes it: ISO 8601 to the millisecond, with its offset."""
    return moment.isoformat(timespec="milliseconds")


@dataclass(frozen=True)
class RunManifest:
    """The contents of ``manifest.json``.

    :param run_id: a random 32-hex-digit id, unique across machines; any unique prefix identifies the run.
    :param kind: what made the run, e.g. ``"train"`` or ``"eval"``.
    :param name: the run's name (the last part of its folder name).
    :param status: see :class:`RunStatus`.
    :param seed: the master seed, or ``None`` if the run is not seeded.
    :param argv: the command line that started the run.
    :param overrides: the Hydra override strings of the run's config.
    :param cwd: the working directory of the command.
    :param git_revision: the herdctl source commit, ``"unknown"`` outside a git checkout.
    :param git_dirty: whether that source had uncommitted changes (``None`` if unknown).
    :param herdctl_version: the installed herdctl version.
    :param python: the Python version.
    :param host: the host the (latest) process ran on.
    :param pid: the id of that process.
    :param pid_start: the process's start token (see :mod:`herdctl.tracking.process`), or ``None``.
    :param started_at: ISO 8601 time with offset at which the run was created.
    :param updated_at: ISO 8601 time of the latest manifest write.
    :param ended_at: ISO 8601 time at which it reached a terminal status (``None`` while running).
    :param level: the curriculum level reached (0-based), ``None`` before the first.
    :param level_name: that level's name, e.g. ``"formation-1"``.
    :param timesteps: environment steps trained so far.
    :param attempts: 1, plus one for every resume.
    :param error: why the run failed (``"<ExceptionType>: <message>"``), else ``None``.
    :param extra: further JSON values that train, eval or report attach (e.g. best effectiveness).
    """

    run_id: str
    kind: str
    name: str
    status: RunStatus
    seed: int | None
    argv: tuple[str, ...]
    overrides: tuple[str, ...]
    cwd: str
    git_revision: str
    git_dirty: bool | None
    herdctl_version: str
    python: str
    host: str
    pid: int
    pid_start: str | None
    started_at: str
    updated_at: str
    ended_at: str | None = None
    level: int | None = None
    level_name: str | None = None
    timesteps: int | None = None
    attempts: int = 1
    error: str | None = None
    extra: Mapping[str, Any] = field(default_factory=dict)

    @property
    def process(self) -> ProcessIdentity:
        """The process that owns (or owned) the run."""
        return ProcessIdentity(self.host, self.pid, self.pid_start)

    @property
    def duration_s(self) -> float | None:
        """Seconds from start to end, or ``None`` while running."""
        if self.ended_at is None:
            return None
        return (
            datetime.fromisoformat(self.ended_at) - datetime.fromisoformat(self.started_at)
        ).total_seconds()

    def to_dict(self) -> dict[str, Any]:
        """The JSON object written to ``manifest.json``."""
        data: dict[str, Any] = {"format": MANIFEST_FORMAT}
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if isinstance(value, tuple):
                value = list(value)
            elif isinstance(value, RunStatus):
                value = value.value
            elif isinstance(value, Mapping):
                value = dict(value)
            data[f.name] = value
        return data

    @classmethod
    def from_dict(cls, data: Any, source: str | Path = "manifest") -> RunManifest:
        """Check and convert a decoded ``manifest.json``; a :class:`RunFolderError` names any problem."""

        def damaged(detail: str) -> RunFolderError:
            return RunFolderError(f"damaged run manifest {source}: {detail}")

        if not isinstance(data, dict):
            raise damaged(f"expected a JSON object, got {type(data).__name__}")
        fmt = data.get("format")
        if not isinstance(fmt, int) or isinstance(fmt, bool):
            raise damaged(f"'format' is {fmt!r}: expected an integer")
        if fmt > MANIFEST_FORMAT:
            raise damaged(
                f"format {fmt} is newer than this herdctl reads (<= {MANIFEST_FORMAT}): upgrade herdctl"
            )
        kwargs: dict[str, Any] = {}
        for f in dataclasses.fields(cls):
            if f.name not in data:
                if f.default is not dataclasses.MISSING or f.default_factory is not dataclasses.MISSING:
                    continue
                raise damaged(f"missing key '{f.name}'")
            value = data[f.name]
            allowed = _FIELD_TYPES[f.name]
            if not _has_type(value, allowed):
                names = " or ".join("null" if t is type(None) else t.__name__ for t in allowed)
                raise damaged(f"'{f.name}' is {value!r}: expected {names}")
            kwargs[f.name] = value
        try:
            kwargs["status"] = RunStatus(kwargs["status"])
        except ValueError:
            raise damaged(
                f"'status' is {kwargs['status']!r}: expected one of {', '.join(RunStatus)}"
            ) from None
        for key in ("argv", "overrides"):
            if not all(isinstance(v, str) for v in kwargs[key]):
                raise damaged(f"'{key}' must be a list of strings, got {kwargs[key]!r}")
            kwargs[key] = tuple(kwargs[key])
        for key in ("started_at", "updated_at", "ended_at"):
            if kwargs.get(key) is not None:
                try:
                    datetime.fromisoformat(kwargs[key])
                except ValueError:
                    raise damaged(f"'{key}' is {kwargs[key]!r}: expected an ISO 8601 time") from None
        return cls(**kwargs)


_FIELD_TYPES: dict[str, tuple[type, ...]] = {
    "run_id": (str,),
    "kind": (str,),
    "name": (str,),
    "status": (str,),
    "seed": (int, type(None)),
    "argv": (list,),
    "overrides": (list,),
    "cwd": (str,),
    "git_revision": (str,),
    "git_dirty": (bool, type(None)),
    "herdctl_version": (str,),
    "python": (str,),
    "host": (str,),
    "pid": (int,),
    "pid_start": (str, type(None)),
    "started_at": (str,),
    "updated_at": (str,),
    "ended_at": (str, type(None)),
    "level": (int, type(None)),
    "level_name": (str, type(None)),
    "timesteps": (int, type(None)),
    "attempts": (int,),
    "error": (str, type(None)),
    "extra": (dict,),
}


def _has_type(value: Any, allowed: tuple[type, ...]) -> bool:
    if isinstance(value, bool) and bool not in allowed:
        return False  # JSON true is not an integer here
    return isinstance(value, allowed)


def check_extra(extra: Mapping[str, Any]) -> None:
    """:class:`RunFolderError` unless ``extra`` (a manifest's ``extra``) holds finite JSON values only."""
    try:
        json.dumps(extra, allow_nan=False)
    except (TypeError, ValueError) as exc:
        raise RunFolderError(
            f"extra values must be finite JSON values (numbers, strings, ...): {exc}"
        ) from exc


def new_manifest(
    name: str,
    kind: str,
    seed: int | None,
    argv: Sequence[str] | None,
    overrides: Sequence[str],
    extra: Mapping[str, Any] | None,
    moment: datetime,
) -> RunManifest:
    """The manifest of a run made now by this process (revision, host, pid, Python, herdctl version), marked
    running; ``seed`` and ``extra`` are checked (:class:`RunFolderError`). Parameters as
    :meth:`herdctl.tracking.run_folder.RunFolder.create`; ``moment``: its start time."""
    if seed is not None and (isinstance(seed, bool) or not isinstance(seed, int)):
        raise RunFolderError(f"seed={seed!r} is not allowed: expected an integer or None")
    extra = dict(extra or {})
    check_extra(extra)
    rev = git_revision()
    me = current_process()
    stamp = iso(moment)
    return RunManifest(
        run_id=uuid.uuid4().hex,
        kind=kind,
        name=name,
        status=RunStatus.RUNNING,
        seed=seed,
        argv=tuple(sys.argv if argv is None else argv),
        overrides=tuple(overrides),
        cwd=os.getcwd(),
        git_revision=rev.revision,
        git_dirty=rev.dirty,
        herdctl_version=__version__,
        python=platform.python_version(),
        host=me.host,
        pid=me.pid,
        pid_start=me.start_token,
        started_at=stamp,
        updated_at=stamp,
        extra=extra,
    )
