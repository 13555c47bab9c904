"""git_revision: the commit and dirty flag of a checkout, "unknown" elsewhere."""

from __future__ import annotations

import subprocess
from pathlib import Path

from herdctl.tracking import GitRevision, git_revision


def _git(repo: Path, *args: str) -> str:
    cmd = ["git", "-c", "user.name=t", "-c", "user.email=t@example.org", "-c", "commit.gpgsign=false", *args]
    return subprocess.run(cmd, cwd=repo, check=True, capture_output=True, text=True).stdout.strip()


def test_revision_and_dirty_flag_of_a_repository(tmp_path: Path) -> None:
    _git(tmp_path, "init", "-q")
    (tmp_path / "a.py").write_text("x = 1\n")
    (tmp_path / ".gitignore").write_text("runs/\n")
    _git(tmp_path, "add", ".")
    _git(tmp_path, "commit", "-q", "-m", "first")
    head = _git(tmp_path, "rev-parse", "HEAD")
    (tmp_path / "runs").mkdir()
    (tmp_path / "runs" / "out.txt").write_text("ignored files do not count\n")
    assert git_revision(tmp_path) == GitRevision(head, False)
    assert git_revision(tmp_path / "a.py") == GitRevision(head, False)  # a file inside works too
    (tmp_path / "a.py").write_text("x = 2\n")
    assert git_revision(tmp_path) == GitRevision(head, True)
    _git(tmp_path, "checkout", "-q", "a.py")
    (tmp_path / "new.py").write_text("")
    assert git_revision(tmp_path) == GitRevision(head, True)  # untracked source counts


def test_outside_a_repository_the_revision_is_unknown(tmp_path: Path) -> None:
    assert git_revision(tmp_path) == GitRevision("unknown", None)


def test_an_empty_repository_has_no_revision(tmp_path: Path) -> None:
    _git(tmp_path, "init", "-q")
    assert git_revision(tmp_path) == GitRevision("unknown", None)
