"""Atomic file writes: a reader sees the old file or the new one, never half of one.

Every file herdctl rewrites in place (manifests, checkpoints, ``episodes.csv``, ``summary.json``,
``sweep.json``, stored benchmark results) goes through :func:`atomic_file`: the bytes go to a temporary file
beside the target (``.<name>.<pid>.partial``: hidden, and one per process, so two processes rewriting the
same file never share one), are flushed to disk, and replace the target in one ``os.replace``. On any failure
the temporary file is removed and the target is left as it was.
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import IO, Any

PARTIAL_SUFFIX = ".partial"


def partial_path(path: Path) -> Path:
    """The temporary name this process writes ``path`` under before renaming it into place."""
    return path.with_name(f".{path.name}.{os.getpid()}{PARTIAL_SUFFIX}")


@contextmanager
def atomic_file(path: str | Path, mode: str = "w", **open_kwargs: Any) -> Iterator[IO[Any]]:
    """Open a temporary file that replaces ``path`` when the block ends without an exception.

    :param path: the file to write; its folder is made if missing.
    :param mode: ``"w"`` (text, UTF-8 unless ``encoding`` says otherwise) or ``"wb"``.
    :param open_kwargs: passed to :func:`open` (e.g. ``newline=""`` for :mod:`csv`).
    """
    if mode not in ("w", "wb"):
        raise ValueError(f"atomic_file mode {mode!r}: allowed 'w' or 'wb'")
    path = Path(path)
    if mode == "w":
        open_kwargs.setdefault("encoding", "utf-8")
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = partial_path(path)
    try:
        with open(tmp, mode, **open_kwargs) as fh:
            yield fh
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def write_atomic(path: str | Path, data: str | bytes) -> Path:
    """Write ``data`` (text as UTF-8, or bytes) to ``path`` through :func:`atomic_file`; returns ``path``."""
    with atomic_file(path, "wb" if isinstance(data, bytes) else "w") as fh:
        fh.write(data)
    return Path(path)
