"""The git revision of the herdctl source a run was started from."""

from __future__ import annotations

import subprocess
from pathlib import Path
from typing import NamedTuple

UNKNOWN_REVISION = "unknown"

# Seconds to wait for git before giving up (a network filesystem can be slow; a run must not hang on it).
GIT_TIMEOUT_S = 10.0


class GitRevision(NamedTuple):
    """A commit and whether the working tree differs from it.

    :param revision: the full commit hash of ``HEAD``, or ``"unknown"`` outside a git repository (or
        without git installed).
    :param dirty: ``True`` if tracked files are modified or untracked files exist (ignored files do not
        count), ``False`` for a clean tree, ``None`` where the revision is unknown.
    """

    revision: str
    dirty: bool | None


def git_revision(path: str | Path | None = None) -> GitRevision:
    """The revision of the git repository holding ``path`` (default: the herdctl source itself).

    Never raises: outside a repository, without git, or when git fails, the revision is ``"unknown"``.
    """
    where = Path(path) if path is not None else Path(__file__).resolve().parent
    if not where.is_dir():
        where = where.parent
    try:
        head = _git(where, "rev-parse", "--verify", "HEAD")
        status = _git(where, "status", "--porcelain")
    except (OSError, subprocess.SubprocessError):
        return GitRevision(UNKNOWN_REVISION, None)
    return GitRevision(head.strip(), bool(status.strip()))


def _git(cwd: Path, *args: str) -> str:
    result = subprocess.run(
        ["git", *args],
        cwd=cwd,
        capture_output=True,
        text=True,
        timeout=GIT_TIMEOUT_S,
        check=True,
    )
    return result.stdout
