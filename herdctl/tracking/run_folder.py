"""Run folders: one per training run or evaluation, laid out the way rl-baselines3-zoo and Hydra users know.

::

    runs/<YYYY-MM-DD>/<HH-MM-SS>-<name>/
        .hydra/          config.yaml, overrides.yaml (and hydra.yaml when Hydra made the folder)
        manifest.json    who ran what, from which revision, with which seed, and how it ended
        checkpoints/     level-<k>-<name>.zip, periodic and final checkpoints
        logs/            train.mcap and other MCAP logs

The manifest is rewritten atomically (a temporary file, then ``os.replace``), so a reader never sees half of
one. A new folder is made under a hidden temporary name and renamed into place once complete, so a failure
during creation leaves no half-made run behind. Typical use::

    with RunFolder.create("runs", "paper", config, seed=0) as run:
        ...                         # train; run.update(level=3, timesteps=n) as the curriculum advances
    # leaving the block marks the run completed, failed, or interrupted (Ctrl-C)

A run whose manifest says ``running`` but whose process has died (``kill -9``, a crash of the machine) shows
as ``dead`` in :attr:`RunFolder.effective_status` and can be continued with :meth:`RunFolder.resume`.
"""

from __future__ import annotations

import dataclasses
import json
import os
import re
import shutil
import uuid
from collections.abc import Iterator, Mapping, Sequence
from datetime import datetime
from pathlib import Path
from types import TracebackType
from typing import TYPE_CHECKING, Any

from herdctl.tracking.atomic import write_atomic
from herdctl.tracking.errors import RunFolderError
from herdctl.tracking.formats import MANIFEST, train_log_name
from herdctl.tracking.manifest import RunManifest, RunStatus, check_extra, iso, local_now, new_manifest
from herdctl.tracking.process import current_process, process_alive

if TYPE_CHECKING:
    from omegaconf import DictConfig

MANIFEST_NAME = MANIFEST
HYDRA_DIR = ".hydra"
CHECKPOINTS_DIR = "checkpoints"
LOGS_DIR = "logs"
# Effective status of a run left "running" by a process that no longer exists.
DEAD = "dead"

_NAME_RE = re.compile(r"[A-Za-z0-9][A-Za-z0-9._-]{0,99}")
_TEMP_PREFIX = ".creating-"
# Files Hydra puts in a run folder before the task runs: .hydra/ and the job's log file.
_HYDRA_MADE = re.compile(r"\.hydra|[^/]+\.log")


def write_json_atomic(path: Path, data: Any) -> None:
    """Write ``data`` as JSON to ``path`` so that readers see the old file or the new one, never a mix.

    The text goes to a temporary file beside ``path``, is flushed to disk, and replaces ``path`` in one
    ``os.replace`` (:func:`herdctl.tracking.atomic.write_atomic`); on any failure the temporary file is
    removed and ``path`` is left as it was.
    """
    write_atomic(path, json.dumps(data, indent=2) + "\n")


def write_hydra_config(
    run_dir: str | Path, config: DictConfig | Mapping[str, Any], overrides: Sequence[str] = ()
) -> Path:
    """Write ``.hydra/config.yaml`` and ``.hydra/overrides.yaml`` as Hydra does, for runs made without it.

    A ``DictConfig`` is written unresolved (interpolations kept), as Hydra writes it.

    :return: the ``.hydra`` folder.
    """
    from omegaconf import DictConfig, OmegaConf
    from omegaconf.errors import OmegaConfBaseException

    hydra_dir = Path(run_dir) / HYDRA_DIR
    hydra_dir.mkdir(parents=True, exist_ok=True)
    try:
        cfg = config if isinstance(config, DictConfig) else OmegaConf.create(dict(config))
        text = OmegaConf.to_yaml(cfg)
    except (OmegaConfBaseException, ValueError, TypeError) as exc:
        raise RunFolderError(f"the run's config cannot be written as YAML: {exc}") from exc
    (hydra_dir / "config.yaml").write_text(text, encoding="utf-8")
    (hydra_dir / "overrides.yaml").write_text(OmegaConf.to_yaml(OmegaConf.create(list(overrides))))
    return hydra_dir


def _check_name(name: str) -> None:
    if not isinstance(name, str) or not _NAME_RE.fullmatch(name):
        raise RunFolderError(
            f"run name {name!r} is not allowed: use 1-100 letters, digits, '.', '_' or '-', "
            "starting with a letter or digit"
        )


class RunFolder:
    """One run's folder and manifest. Make one with :meth:`create`, :meth:`create_at`, :meth:`open` or
    :meth:`resume`; use it as a context manager to record how the run ends.

    The manifest held here is the one this object last wrote or read; :meth:`reload` re-reads it.
    """

    def __init__(self, path: Path, manifest: RunManifest) -> None:
        self.path = path
        self._manifest = manifest

    # -- making and finding runs ---------------------------------------------------------------------

    @classmethod
    def create(
        cls,
        root: str | Path,
        name: str,
        config: DictConfig | Mapping[str, Any] | None = None,
        *,
        seed: int | None = None,
        argv: Sequence[str] | None = None,
        overrides: Sequence[str] = (),
        kind: str = "train",
        extra: Mapping[str, Any] | None = None,
        now: datetime | None = None,
    ) -> RunFolder:
        """Make ``<root>/<date>/<time>-<name>/`` complete, or nothing at all, and mark the run running.

        :param root: the runs folder, e.g. ``runs``.
        :param name: the run name: letters, digits, ``.``, ``_``, ``-``.
        :param config: the composed config, written to ``.hydra/config.yaml`` (omit when Hydra wrote it).
        :param seed: the master seed.
        :param argv: the command line (default ``sys.argv``).
        :param overrides: the Hydra overrides, written to ``.hydra/overrides.yaml`` and the manifest.
        :param kind: ``"train"``, ``"eval"``, ...
        :param extra: JSON values to keep in the manifest's ``extra``.
        :param now: the creation time (default: now); names the folder.

        If ``<time>-<name>`` exists already (two runs in the same second), ``-2``, ``-3``, ... is appended.
        """
        _check_name(name)
        moment = now.astimezone() if now is not None else local_now()
        day_dir = Path(root) / moment.strftime("%Y-%m-%d")
        leaf = f"{moment.strftime('%H-%M-%S')}-{name}"
        made_day = not day_dir.exists()
        day_dir.mkdir(parents=True, exist_ok=True)
        tmp = day_dir / f"{_TEMP_PREFIX}{leaf}-{uuid.uuid4().hex[:8]}"
        try:
            tmp.mkdir()
            manifest = new_manifest(name, kind, seed, argv, overrides, extra, moment)
            _populate(tmp, manifest, config, overrides)
            final = _rename_unique(tmp, day_dir, leaf)
        except BaseException:
            shutil.rmtree(tmp, ignore_errors=True)
            if made_day:
                _rmdir_if_empty(day_dir)
            raise
        return cls(final, manifest)

    @classmethod
    def create_at(
        cls,
        path: str | Path,
        name: str,
        config: DictConfig | Mapping[str, Any] | None = None,
        *,
        seed: int | None = None,
        argv: Sequence[str] | None = None,
        overrides: Sequence[str] = (),
        kind: str = "train",
        extra: Mapping[str, Any] | None = None,
    ) -> RunFolder:
        """Make a run in a given folder, typically Hydra's (``HydraConfig.get().runtime.output_dir``).

        The folder may exist with Hydra's ``.hydra/`` and log file in it; ``.hydra/config.yaml`` is written
        only if missing. Everything but the manifest is written first and the manifest last, so a failure
        leaves a folder without a manifest, which :func:`discard_unstarted` removes. Parameters as
        :meth:`create`.
        """
        _check_name(name)
        folder = Path(path)
        if (folder / MANIFEST_NAME).exists():
            raise RunFolderError(
                f"{folder} is a run already (it has {MANIFEST_NAME}): open or resume it instead"
            )
        if folder.exists() and not folder.is_dir():
            raise RunFolderError(f"cannot make a run at {folder}: it is a file, not a folder")
        made = not folder.exists()
        folder.mkdir(parents=True, exist_ok=True)
        try:
            manifest = new_manifest(name, kind, seed, argv, overrides, extra, local_now())
            has_config = (folder / HYDRA_DIR / "config.yaml").exists()
            _populate(folder, manifest, None if has_config else config, overrides)
        except BaseException:
            if made:
                shutil.rmtree(folder, ignore_errors=True)
            raise
        return cls(folder, manifest)

    @classmethod
    def open(cls, path: str | Path) -> RunFolder:
        """Open a run folder; :class:`RunFolderError` if it is missing, not a run, or damaged."""
        folder = Path(path)
        if not folder.exists():
            raise RunFolderError(f"no run folder at {folder}: the path does not exist")
        if not folder.is_dir():
            raise RunFolderError(
                f"{folder} is not a run folder: it is a file (a run folder holds {MANIFEST_NAME})"
            )
        return cls(folder, _read_manifest(folder))

    @classmethod
    def resume(cls, path: str | Path, *, force: bool = False) -> RunFolder:
        """Open a run that was interrupted, failed, or died, and mark it running again in this process.

        :param force: also take over a run marked running on another host, whose process cannot be checked.
        :raises RunFolderError: the run completed, or its process still runs (or may, on another host).
        """
        run = cls.open(path)
        run.check_resumable(force=force)
        m = run.manifest
        me = current_process()
        run._write(
            dataclasses.replace(
                m,
                status=RunStatus.RUNNING,
                host=me.host,
                pid=me.pid,
                pid_start=me.start_token,
                ended_at=None,
                error=None,
                attempts=m.attempts + 1,
                updated_at=iso(local_now()),
            )
        )
        return run

    def check_resumable(self, *, force: bool = False) -> None:
        """What :meth:`resume` checks, without writing anything: :class:`RunFolderError` if the run completed
        or its process still runs (or may, on another host, unless ``force``)."""
        run, m = self, self.manifest
        if m.status is RunStatus.COMPLETED:
            raise RunFolderError(
                f"cannot resume {run.path}: it completed (start a new run from its checkpoint)"
            )
        if m.status is RunStatus.RUNNING:
            alive = process_alive(m.process)
            if alive or (alive is None and not force):
                where = f"pid {m.pid} on {m.host}"
                hint = "" if alive else " (another host: pass force=True if that process is gone)"
                raise RunFolderError(f"cannot resume {run.path}: it is still running as {where}{hint}")

    # -- what is inside --------------------------------------------------------------------------------

    @property
    def manifest(self) -> RunManifest:
        """The manifest as last written or read by this object."""
        return self._manifest

    @property
    def status(self) -> RunStatus:
        """The recorded status."""
        return self._manifest.status

    @property
    def effective_status(self) -> str:
        """The recorded status, except ``"dead"`` for a run marked running whose process is gone.

        A run marked running on another host stays ``"running"``: its process cannot be checked from here.
        """
        if self._manifest.status is RunStatus.RUNNING and process_alive(self._manifest.process) is False:
            return DEAD
        return self._manifest.status.value

    @property
    def run_id(self) -> str:
        """The run's unique id."""
        return self._manifest.run_id

    @property
    def hydra_dir(self) -> Path:
        """``.hydra/``: the composed config and its overrides."""
        return self.path / HYDRA_DIR

    @property
    def checkpoints_dir(self) -> Path:
        """``checkpoints/``."""
        return self.path / CHECKPOINTS_DIR

    @property
    def logs_dir(self) -> Path:
        """``logs/``: MCAP logs."""
        return self.path / LOGS_DIR

    def log_path(self, name: str = train_log_name(1)) -> Path:
        """A file in ``logs/``."""
        return self.logs_dir / name

    def load_config(self) -> DictConfig:
        """The run's composed config from ``.hydra/config.yaml`` (unresolved, as saved)."""
        from omegaconf import DictConfig, OmegaConf

        path = self.hydra_dir / "config.yaml"
        if not path.is_file():
            raise RunFolderError(f"run {self.path} has no saved config: {path} is missing")
        try:
            cfg = OmegaConf.load(path)
        except Exception as exc:  # yaml and omegaconf raise several unrelated types
            raise RunFolderError(f"damaged run config {path}: {exc}") from exc
        if not isinstance(cfg, DictConfig):
            raise RunFolderError(f"damaged run config {path}: expected a mapping, got a list")
        return cfg

    def reload(self) -> RunManifest:
        """Re-read the manifest from disk (another process may have written it)."""
        self._manifest = _read_manifest(self.path)
        return self._manifest

    # -- recording progress ----------------------------------------------------------------------------

    def update(
        self,
        *,
        status: RunStatus | str | None = None,
        level: int | None = None,
        level_name: str | None = None,
        timesteps: int | None = None,
        error: str | None = None,
        extra: Mapping[str, Any] | None = None,
    ) -> RunManifest:
        """Record progress or an end, and rewrite the manifest atomically. Arguments left ``None`` keep
        their value; ``extra`` is merged into the manifest's ``extra``.

        Allowed status changes: ``running`` to any terminal status (which sets ``ended_at``). A terminal
        status cannot change (use :meth:`resume` to continue an interrupted or failed run).
        """
        m = self._manifest
        changes: dict[str, Any] = {"updated_at": iso(local_now())}
        if status is not None:
            new = _parse_status(status)
            if new is not m.status:
                if m.status.terminal:
                    how = "RunFolder.resume continues it" if new is RunStatus.RUNNING else "it has ended"
                    raise RunFolderError(
                        f"run {self.path} is {m.status.value}: "
                        f"cannot change its status to {new.value} ({how})"
                    )
                changes["status"] = new
                changes["ended_at"] = changes["updated_at"]
        for key, value in (("level", level), ("timesteps", timesteps)):
            if value is not None:
                if isinstance(value, bool) or not isinstance(value, int) or value < 0:
                    raise RunFolderError(f"{key}={value!r} is out of range: allowed an integer >= 0")
                changes[key] = value
        if level_name is not None:
            changes["level_name"] = str(level_name)
        if error is not None:
            changes["error"] = str(error)
        if extra:
            merged = {**m.extra, **extra}
            check_extra(merged)
            changes["extra"] = merged
        return self._write(dataclasses.replace(m, **changes))

    def __enter__(self) -> RunFolder:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        """Mark the run completed (no exception, or ``SystemExit(0)``), interrupted (``KeyboardInterrupt``)
        or failed (anything else, with the error recorded). A run already marked terminal is left as it is.
        The exception, if any, propagates."""
        if self._manifest.status.terminal:
            return
        if exc is None or (isinstance(exc, SystemExit) and exc.code in (0, None)):
            self.update(status=RunStatus.COMPLETED)
        elif isinstance(exc, KeyboardInterrupt):
            self.update(status=RunStatus.INTERRUPTED)
        else:
            self.update(status=RunStatus.FAILED, error=f"{type(exc).__name__}: {exc}")

    def __repr__(self) -> str:
        return f"RunFolder({str(self.path)!r}, status={self.effective_status!r})"

    def _write(self, manifest: RunManifest) -> RunManifest:
        write_json_atomic(self.path / MANIFEST_NAME, manifest.to_dict())
        self._manifest = manifest
        return manifest


def iter_run_dirs(root: str | Path) -> Iterator[Path]:
    """Every folder under ``root`` holding a ``manifest.json``, sorted; hidden folders are skipped.

    Folders are not opened: :meth:`RunFolder.open` each and handle :class:`RunFolderError` for damaged ones.
    """
    root = Path(root)
    if not root.is_dir():
        return
    for dirpath, dirnames, filenames in os.walk(root):
        if MANIFEST_NAME in filenames:
            dirnames.clear()  # a run's own subfolders hold no runs
            yield Path(dirpath)
            continue
        dirnames[:] = sorted(d for d in dirnames if not d.startswith("."))


def discard_unstarted(path: str | Path) -> bool:
    """Remove a folder that Hydra made for a run that never started (a config error before
    :meth:`RunFolder.create_at`): one without a manifest, holding only ``.hydra/``, log files, or nothing.

    :return: ``True`` if removed, ``False`` if there was no such folder.
    :raises RunFolderError: the folder is a run or holds other files, which are never deleted.
    """
    folder = Path(path)
    if not folder.is_dir():
        return False
    if (folder / MANIFEST_NAME).exists():
        raise RunFolderError(f"not discarding {folder}: it is a run (it has {MANIFEST_NAME})")
    others = sorted(p.name for p in folder.iterdir() if not _HYDRA_MADE.fullmatch(p.name))
    if others:
        raise RunFolderError(f"not discarding {folder}: it holds {', '.join(others)}, not only Hydra's files")
    shutil.rmtree(folder)
    _rmdir_if_empty(folder.parent)
    return True


def _parse_status(status: RunStatus | str) -> RunStatus:
    try:
        return RunStatus(status)
    except ValueError:
        raise RunFolderError(f"status={status!r} is unknown: allowed {', '.join(RunStatus)}") from None


def _populate(
    folder: Path,
    manifest: RunManifest,
    config: DictConfig | Mapping[str, Any] | None,
    overrides: Sequence[str],
) -> None:
    if config is not None:
        write_hydra_config(folder, config, overrides)
    (folder / CHECKPOINTS_DIR).mkdir(exist_ok=True)
    (folder / LOGS_DIR).mkdir(exist_ok=True)
    write_json_atomic(folder / MANIFEST_NAME, manifest.to_dict())


def _rename_unique(tmp: Path, day_dir: Path, leaf: str, attempts: int = 100) -> Path:
    for n in range(1, attempts + 1):
        final = day_dir / (leaf if n == 1 else f"{leaf}-{n}")
        if final.exists():
            continue
        try:
            os.rename(tmp, final)
        except OSError:
            if final.exists():  # another process took the name between the check and the rename
                continue
            raise
        return final
    raise RunFolderError(f"no free run folder name for {leaf} in {day_dir} after {attempts} tries")


def _rmdir_if_empty(folder: Path) -> None:
    try:
        folder.rmdir()
    except OSError:
        pass


def _read_manifest(folder: Path) -> RunManifest:
    path = folder / MANIFEST_NAME
    if not path.is_file():
        raise RunFolderError(
            f"{folder} is not a run folder: it has no {MANIFEST_NAME} "
            f"(a run folder holds {MANIFEST_NAME}, {HYDRA_DIR}/, {CHECKPOINTS_DIR}/ and {LOGS_DIR}/)"
        )
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise RunFolderError(f"damaged run manifest {path}: not readable JSON ({exc})") from exc
    return RunManifest.from_dict(data, path)
