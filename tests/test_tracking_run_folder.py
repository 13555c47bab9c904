"""Run folders: layout, manifest round trip and atomicity, errors, status transitions, dead processes."""

from __future__ import annotations

import dataclasses
import json
import os
import re
import subprocess
import sys
from datetime import datetime
from pathlib import Path

import pytest
import yaml
from omegaconf import OmegaConf

from herdctl._version import __version__
from herdctl.tracking import (
    DEAD,
    RunFolder,
    RunFolderError,
    RunManifest,
    RunStatus,
    discard_unstarted,
    iter_run_dirs,
    write_hydra_config,
)
from herdctl.tracking import run_folder as run_folder_module

CONFIG = {"seed": 3, "env": {"control_hz": 10.0, "cattle": {"count": 16}}, "drones": {"min": 4, "max": 12}}
NOW = datetime(2026, 3, 14, 15, 9, 26).astimezone()


def make_run(root: Path, name: str = "smoke", **kwargs) -> RunFolder:
    kwargs.setdefault("seed", 3)
    kwargs.setdefault("argv", ["herdctl", "train", "seed=3"])
    kwargs.setdefault("overrides", ["seed=3"])
    kwargs.setdefault("now", NOW)
    return RunFolder.create(root, name, CONFIG, **kwargs)


def test_create_lays_out_the_folder_and_the_manifest_round_trips(tmp_path: Path) -> None:
    run = make_run(tmp_path / "runs")
    assert run.path == tmp_path / "runs" / "2026-03-14" / "15-09-26-smoke"
    assert sorted(p.name for p in run.path.iterdir()) == [".hydra", "checkpoints", "logs", "manifest.json"]
    assert yaml.safe_load((run.hydra_dir / "config.yaml").read_text()) == CONFIG
    assert yaml.safe_load((run.hydra_dir / "overrides.yaml").read_text()) == ["seed=3"]
    assert OmegaConf.to_container(run.load_config()) == CONFIG

    m = run.manifest
    assert (m.status, m.seed, m.name, m.kind, m.attempts) == (RunStatus.RUNNING, 3, "smoke", "train", 1)
    assert m.argv == ("herdctl", "train", "seed=3") and m.overrides == ("seed=3",)
    assert m.pid == os.getpid() and m.herdctl_version == __version__
    assert re.fullmatch(r"[0-9a-f]{40}|unknown", m.git_revision)
    assert re.fullmatch(r"[0-9a-f]{32}", m.run_id)
    assert datetime.fromisoformat(m.started_at) == NOW and m.ended_at is None

    on_disk = json.loads((run.path / "manifest.json").read_text())
    assert on_disk["format"] == 1 and on_disk["status"] == "running" and on_disk["argv"] == list(m.argv)
    assert RunFolder.open(run.path).manifest == m
    assert RunManifest.from_dict(m.to_dict()) == m


def test_two_runs_in_the_same_second_get_distinct_folders(tmp_path: Path) -> None:
    first, second = make_run(tmp_path), make_run(tmp_path)
    assert second.path.name == "15-09-26-smoke-2" and first.run_id != second.run_id
    assert list(iter_run_dirs(tmp_path)) == [first.path, second.path]


@pytest.mark.parametrize("name", ["", "a/b", "../up", "-x", "with space", "x" * 101])
def test_a_bad_run_name_is_refused(tmp_path: Path, name: str) -> None:
    with pytest.raises(RunFolderError, match="run name .* is not allowed: use 1-100 letters"):
        make_run(tmp_path, name)
    assert list(tmp_path.iterdir()) == []


def test_a_failed_creation_leaves_no_half_made_folder(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    def broken(path: Path, data: object) -> None:
        path.write_text("{")  # half a manifest, then the disk fills up
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(run_folder_module, "write_json_atomic", broken)
    with pytest.raises(OSError, match="No space left"):
        make_run(tmp_path / "runs")
    assert list((tmp_path / "runs").iterdir()) == []  # not even the date folder


def test_a_config_that_is_not_yaml_leaves_nothing(tmp_path: Path) -> None:
    with pytest.raises(RunFolderError, match="cannot be written as YAML"):
        RunFolder.create(tmp_path, "x", {"bad": object()}, now=NOW)
    assert list(tmp_path.iterdir()) == []


def test_manifest_writes_are_atomic(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    run = make_run(tmp_path)
    before = (run.path / "manifest.json").read_bytes()

    def crash(fd: int) -> None:
        raise OSError(5, "I/O error")

    monkeypatch.setattr(run_folder_module.os, "fsync", crash)
    with pytest.raises(OSError, match="I/O error"):
        run.update(level=4)
    assert (run.path / "manifest.json").read_bytes() == before  # the old manifest, whole
    assert sorted(p.name for p in run.path.iterdir()) == [".hydra", "checkpoints", "logs", "manifest.json"]
    monkeypatch.undo()
    inode = (run.path / "manifest.json").stat().st_ino
    run.update(level=4)
    assert (run.path / "manifest.json").stat().st_ino != inode  # replaced, not rewritten in place
    assert RunFolder.open(run.path).manifest.level == 4


def _write_manifest(run: RunFolder, **changes: object) -> None:
    data = run.manifest.to_dict()
    for key, value in changes.items():
        if value is KeyError:
            del data[key]
        else:
            data[key] = value
    (run.path / "manifest.json").write_text(json.dumps(data))


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"pid": "123"}, r"'pid' is '123': expected int"),
        ({"seed": True}, r"'seed' is True: expected int or null"),
        (
            {"status": "paused"},
            r"'status' is 'paused': expected one of running, completed, failed, interrupted",
        ),
        ({"run_id": KeyError}, r"missing key 'run_id'"),
        ({"format": 99}, r"format 99 is newer than this herdctl reads"),
        ({"argv": ["herdctl", 3]}, r"'argv' must be a list of strings"),
        ({"started_at": "yesterday"}, r"'started_at' is 'yesterday': expected an ISO 8601 time"),
    ],
)
def test_a_damaged_manifest_is_a_clear_error(tmp_path: Path, changes: dict, message: str) -> None:
    run = make_run(tmp_path)
    _write_manifest(run, **changes)
    with pytest.raises(RunFolderError, match=rf"damaged run manifest .*manifest\.json: {message}"):
        RunFolder.open(run.path)


@pytest.mark.parametrize("text", ["", '{"format": 1, "run_id": "ab', "[1, 2]", "\xff\xfe"])
def test_a_manifest_that_is_not_a_json_object_is_damaged(tmp_path: Path, text: str) -> None:
    run = make_run(tmp_path)
    (run.path / "manifest.json").write_bytes(text.encode("latin-1"))
    with pytest.raises(RunFolderError, match=r"damaged run manifest .*manifest\.json"):
        RunFolder.open(run.path)


def test_missing_and_not_a_run_folders_are_clear_errors(tmp_path: Path) -> None:
    with pytest.raises(RunFolderError, match=r"no run folder at .*nowhere: the path does not exist"):
        RunFolder.open(tmp_path / "nowhere")
    (tmp_path / "file.txt").write_text("hi")
    with pytest.raises(RunFolderError, match=r"file\.txt is not a run folder: it is a file"):
        RunFolder.open(tmp_path / "file.txt")
    (tmp_path / "plain").mkdir()
    with pytest.raises(RunFolderError, match=r"plain is not a run folder: it has no manifest\.json"):
        RunFolder.open(tmp_path / "plain")


def test_progress_updates_and_status_transitions(tmp_path: Path) -> None:
    run = make_run(tmp_path)
    run.update(level=2, level_name="formation-3", timesteps=40960, extra={"best_effectiveness": 0.5})
    run.update(extra={"note": "ok"})
    m = RunFolder.open(run.path).manifest
    assert (m.level, m.level_name, m.timesteps, m.status) == (2, "formation-3", 40960, RunStatus.RUNNING)
    assert m.extra == {"best_effectiveness": 0.5, "note": "ok"}

    with pytest.raises(RunFolderError, match=r"level=-1 is out of range: allowed an integer >= 0"):
        run.update(level=-1)
    with pytest.raises(RunFolderError, match=r"status='paused' is unknown: allowed running, completed"):
        run.update(status="paused")
    with pytest.raises(RunFolderError, match="finite JSON values"):
        run.update(extra={"x": float("nan")})

    run.update(status="completed", level=6)
    m = RunFolder.open(run.path).manifest
    assert m.status is RunStatus.COMPLETED and m.ended_at is not None and m.duration_s is not None
    with pytest.raises(RunFolderError, match="is completed: cannot change its status to running"):
        run.update(status=RunStatus.RUNNING)
    with pytest.raises(RunFolderError, match="is completed: cannot change its status to failed"):
        run.update(status=RunStatus.FAILED)
    run.update(status="completed", extra={"evaluated": True})  # same status and progress are fine
    assert RunFolder.open(run.path).manifest.extra["evaluated"] is True


@pytest.mark.parametrize(
    ("error", "status", "recorded"),
    [
        (None, RunStatus.COMPLETED, None),
        (KeyboardInterrupt(), RunStatus.INTERRUPTED, None),
        (ValueError("loss is NaN"), RunStatus.FAILED, "ValueError: loss is NaN"),
        (SystemExit(0), RunStatus.COMPLETED, None),
        (SystemExit(2), RunStatus.FAILED, "SystemExit: 2"),
    ],
)
def test_the_context_manager_records_how_the_run_ended(
    tmp_path: Path, error: BaseException | None, status: RunStatus, recorded: str | None
) -> None:
    def body() -> RunFolder:
        with make_run(tmp_path) as run:
            run.update(level=1)
            if error is not None:
                raise error
        return run

    if error is None:
        path = body().path
    else:
        with pytest.raises(type(error)):  # the exception is not swallowed
            body()
        (path,) = iter_run_dirs(tmp_path)
    m = RunFolder.open(path).manifest
    assert (m.status, m.error, m.level) == (status, recorded, 1)
    assert m.ended_at is not None


def test_a_run_already_marked_ended_keeps_its_status_on_exit(tmp_path: Path) -> None:
    with make_run(tmp_path) as run:
        run.update(status="failed", error="diverged")
    assert RunFolder.open(run.path).manifest.status is RunStatus.FAILED


def _dead_run(root: Path) -> Path:
    """A run made by a child process that then died without a word (as under kill -9)."""
    code = (
        "import os, signal, sys\n"
        "from herdctl.tracking import RunFolder\n"
        "run = RunFolder.create(sys.argv[1], 'doomed', seed=1)\n"
        "print(run.path, flush=True)\n"
        "os.kill(os.getpid(), signal.SIGKILL)\n"
    )
    proc = subprocess.run([sys.executable, "-c", code, str(root)], capture_output=True, text=True, timeout=60)
    assert proc.returncode == -9, proc.stderr
    return Path(proc.stdout.strip())


def test_a_run_whose_process_died_shows_as_dead_and_can_be_resumed(tmp_path: Path) -> None:
    path = _dead_run(tmp_path)
    run = RunFolder.open(path)
    assert run.status is RunStatus.RUNNING and run.manifest.pid != os.getpid()
    assert run.effective_status == DEAD

    resumed = RunFolder.resume(path)
    m = RunFolder.open(path).manifest
    assert (m.status, m.pid, m.attempts, m.ended_at) == (RunStatus.RUNNING, os.getpid(), 2, None)
    assert resumed.effective_status == "running"
    with pytest.raises(RunFolderError, match=rf"cannot resume .*: it is still running as pid {os.getpid()}"):
        RunFolder.resume(path)  # this process is alive
    resumed.update(status="interrupted")
    assert RunFolder.resume(path).manifest.attempts == 3


def test_liveness_checks_host_and_pid_reuse(tmp_path: Path) -> None:
    run = make_run(tmp_path)
    assert run.effective_status == "running"
    reused = dataclasses.replace(run.manifest, pid_start="another-boot:12345")
    assert RunFolder(run.path, reused).effective_status == DEAD  # same pid, another process
    elsewhere = dataclasses.replace(run.manifest, host="some-other-host", pid=1)
    assert RunFolder(run.path, elsewhere).effective_status == "running"  # cannot be checked from here
    (run.path / "manifest.json").write_text(json.dumps(elsewhere.to_dict()))
    with pytest.raises(RunFolderError, match="on some-other-host .*pass force=True"):
        RunFolder.resume(run.path)
    assert RunFolder.resume(run.path, force=True).manifest.host == run.manifest.host


def test_a_completed_run_cannot_be_resumed(tmp_path: Path) -> None:
    with make_run(tmp_path) as run:
        pass
    with pytest.raises(RunFolderError, match="it completed"):
        RunFolder.resume(run.path)


def test_create_at_adopts_a_folder_hydra_made_and_discard_removes_an_unstarted_one(tmp_path: Path) -> None:
    hydra_made = tmp_path / "runs" / "2026-03-14" / "15-09-26-paper"
    (hydra_made / ".hydra").mkdir(parents=True)
    (hydra_made / ".hydra" / "config.yaml").write_text("seed: 7\n")
    (hydra_made / "herdctl.log").write_text("")
    run = RunFolder.create_at(hydra_made, "paper", CONFIG, seed=7)
    assert (hydra_made / ".hydra" / "config.yaml").read_text() == "seed: 7\n"  # Hydra's config is kept
    assert (run.checkpoints_dir.is_dir(), run.logs_dir.is_dir(), run.manifest.seed) == (True, True, 7)
    with pytest.raises(RunFolderError, match="is a run already"):
        RunFolder.create_at(hydra_made, "paper")
    with pytest.raises(RunFolderError, match="not discarding .*: it is a run"):
        discard_unstarted(hydra_made)

    unstarted = tmp_path / "runs" / "2026-03-15" / "10-00-00-bad"
    (unstarted / ".hydra").mkdir(parents=True)
    (unstarted / "herdctl.log").write_text("config error\n")
    assert discard_unstarted(unstarted) is True
    assert not unstarted.parent.exists()  # the emptied date folder goes too
    assert discard_unstarted(unstarted) is False

    other = tmp_path / "notes"
    (other / ".hydra").mkdir(parents=True)
    (other / "results.csv").write_text("1,2\n")
    with pytest.raises(RunFolderError, match="it holds results.csv"):
        discard_unstarted(other)
    assert (other / "results.csv").exists()


def test_iter_run_dirs_skips_temporary_and_plain_folders(tmp_path: Path) -> None:
    run = make_run(tmp_path)
    (run.path.parent / ".creating-15-09-26-x-abc").mkdir()
    (run.path.parent / ".creating-15-09-26-x-abc" / "manifest.json").write_text("{}")
    (tmp_path / "plain" / "deeper").mkdir(parents=True)
    assert list(iter_run_dirs(tmp_path)) == [run.path]
    assert list(iter_run_dirs(tmp_path / "missing")) == []


def test_write_hydra_config_keeps_interpolations_like_hydra(tmp_path: Path) -> None:
    cfg = OmegaConf.create({"a": 1, "b": "${a}"})
    hydra_dir = write_hydra_config(tmp_path, cfg, ["a=1"])
    assert "b: ${a}" in (hydra_dir / "config.yaml").read_text()
    run = RunFolder.create_at(tmp_path, "x")
    assert run.load_config().b == 1
    (hydra_dir / "config.yaml").unlink()
    with pytest.raises(RunFolderError, match=r"has no saved config: .*config\.yaml is missing"):
        run.load_config()
