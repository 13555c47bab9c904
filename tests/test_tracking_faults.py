"""Real faults in a child process: kill -9 while logging, and Ctrl-C (SIGINT) during a run."""

from __future__ import annotations

import signal
import subprocess
import sys
from pathlib import Path

from herdctl.tracking import DEAD, McapLogReader, RunFolder, RunStatus

# The child makes a run, logs metrics, and reports progress on stdout.
CHILD = """
import os, signal, sys, time
from herdctl.tracking import McapLogWriter, RunFolder
mode, root = sys.argv[1], sys.argv[2]
# A child inherits its starter's SIGINT disposition and signal mask (a test runner's worker may ignore or
# block it): Ctrl-C's default, raising KeyboardInterrupt, is what this child is about.
signal.signal(signal.SIGINT, signal.default_int_handler)
signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})
with RunFolder.create(root, "child", seed=0) as run, McapLogWriter(run.log_path()) as log:
    print(run.path, flush=True)
    for i in range(50):
        log.write_metrics("/train/metrics", {"i": i}, 0.1 * i)
    if mode == "kill":
        log.flush()  # the 50 messages so far reach the OS; the next 20 stay in the open chunk
        for i in range(50, 70):
            log.write_metrics("/train/metrics", {"i": i}, 0.1 * i)
        os.kill(os.getpid(), signal.SIGKILL)
    run.update(level=2)
    print("ready", flush=True)
    time.sleep(60)  # interrupted by the parent's SIGINT
"""


def _child(mode: str, root: Path) -> subprocess.Popen[str]:
    return subprocess.Popen(
        [sys.executable, "-c", CHILD, mode, str(root)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def test_kill_9_leaves_a_dead_run_and_a_log_readable_up_to_the_last_chunk(tmp_path: Path) -> None:
    proc = _child("kill", tmp_path)
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == -signal.SIGKILL, err
    run = RunFolder.open(out.split()[0])
    assert run.status is RunStatus.RUNNING and run.effective_status == DEAD
    reader = McapLogReader(run.log_path())
    assert [m.data["i"] for m in reader.read("/train/metrics")] == list(range(50))
    assert reader.complete is False and "incomplete" in reader.problem


def test_ctrl_c_marks_the_run_interrupted_and_closes_the_log(tmp_path: Path) -> None:
    proc = _child("interrupt", tmp_path)
    assert proc.stdout is not None
    path = proc.stdout.readline().strip()
    assert proc.stdout.readline().strip() == "ready"
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode != 0 and "KeyboardInterrupt" in err
    m = RunFolder.open(path).manifest
    assert (m.status, m.level, m.error) == (RunStatus.INTERRUPTED, 2, None) and m.ended_at is not None
    reader = McapLogReader(Path(path) / "logs" / "train.mcap")
    assert [m.data["i"] for m in reader.read()] == list(range(50)) and reader.complete is True
