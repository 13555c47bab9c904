"""Fault injection: the faults of issue 17 (kill -9, Ctrl-C, SIGTERM, bad files, sizes), each once, on the
smoke config (the suite's tiny smoke run; the interrupted-and-resumed runs on its short version, whose
uninterrupted run is their reference), and what herdctl must do about each.

Every test also checks the registry: no fault may leave a run that ``herdctl runs`` shows as running.
``make faults`` (tests/fault_campaign.py) is the long version: 20 random kill -9 points through a smoke run.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import pytest
import torch as th
from conftest import SHORT_TRAIN, TINY_TRAIN, WORKER_PROCESSES
from stable_baselines3.common.save_util import load_from_zip_file

from herdctl.config.hydra import compose
from herdctl.config.mapping import to_container
from herdctl.errors import ConfigError, HerdctlError
from herdctl.evaluate.command import evaluate
from herdctl.evaluate.plan import plan_evaluation
from herdctl.registry import scan_runs
from herdctl.tracking import McapLogReader, RunFolder, flatten_metrics
from herdctl.tracking.checkpoint import CheckpointError, read_state
from herdctl.train.callback import CurriculumCallback
from herdctl.train.launch import train_from_args
from herdctl.train.plan import plan_training

SMALL_EVAL = [
    "eval.drone_counts=[4]",
    "eval.episodes=2",
    "eval.episode_seconds=2",
    "eval.trajectory_episodes=0",
]


# -- helpers ------------------------------------------------------------------------------------------------
def _herdctl(args: list[str], cwd: Path, ignore_sigint: bool = False, **kwargs) -> subprocess.Popen[str]:
    """``herdctl ARGS`` in a child process (SIGINT ignored from its start, as a script's background job)."""
    env = dict(os.environ, PYTHONUNBUFFERED="1")

    def ignore() -> None:
        signal.signal(signal.SIGINT, signal.SIG_IGN)

    return subprocess.Popen(
        [sys.executable, "-m", "herdctl.cli", *args],
        cwd=cwd,
        env=env,
        text=True,
        preexec_fn=ignore if ignore_sigint else None,
        **kwargs,
    )


def _wait_for(
    found: Callable[[], list[Path]], what: str, proc: subprocess.Popen, timeout: float = 180
) -> Path:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        hits = found()
        if hits:
            return hits[0]
        if proc.poll() is not None:
            pytest.fail(f"the training process ended (exit {proc.returncode}) before {what}")
        time.sleep(0.01)
    pytest.fail(f"no {what} within {timeout} s")


def _nothing_running(root: Path) -> None:
    """What ``herdctl runs --root ROOT`` would list: no run may show as running."""
    scan = scan_runs(root)
    assert not scan.problems, scan.problems
    running = [str(r.path) for r in scan.records if r.status == "running"]
    assert not running, f"herdctl runs shows these as running: {running}"


def _final_state(run_dir: Path) -> tuple[dict, dict, dict]:
    """The final checkpoint's SB3 data, parameters (policy and Adam) and herdctl state."""
    final = Path(run_dir) / "checkpoints" / "final.zip"
    data, params, _ = load_from_zip_file(final, device="cpu", print_system_info=False)
    return data, params, read_state(final)


def _assert_same_end(run_dir: Path, reference: Path) -> None:
    """The run ended as the uninterrupted reference did: the same weights and Adam state bit for bit, the
    same agent-steps and curriculum levels (each level's outcome)."""
    data, params, state = _final_state(run_dir)
    ref_data, ref_params, ref_state = _final_state(reference)
    for name, tensor in ref_params["policy"].items():
        assert th.equal(params["policy"][name], tensor), f"weight {name} differs"
    adam, ref_adam = params["policy.optimizer"], ref_params["policy.optimizer"]
    assert adam["state"].keys() == ref_adam["state"].keys()
    for key, moments in ref_adam["state"].items():
        for name, value in moments.items():
            assert th.equal(adam["state"][key][name], value), f"Adam {name} of parameter {key} differs"
    assert data["num_timesteps"] == ref_data["num_timesteps"]
    assert state["agent_steps"] == ref_state["agent_steps"]
    levels = {k: v for k, v in RunFolder.open(run_dir).manifest.extra.items() if k.startswith("level_")}
    ref_levels = {k: v for k, v in RunFolder.open(reference).manifest.extra.items() if k.startswith("level_")}
    assert levels == ref_levels


def _digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _newest_checkpoint(folder: Path) -> tuple[Path, dict]:
    """The checkpoint with the most agent-steps (the newest written among equals) and its state."""
    found = [(read_state(p), p) for p in folder.glob("*.zip")]
    state, path = max(found, key=lambda f: (f[0]["agent_steps"], f[1].stat().st_mtime))
    return path, state


def _next_level(state: dict, path: Path) -> int:
    """The level (0-based) a run resumed from the checkpoint must train next: a level checkpoint is taken
    once its level has finished."""
    return int(state.get("next_level", state["level"] + (path.name.startswith("level-"))))


# -- resume is a continuation -------------------------------------------------------------------------------
def test_ctrl_c_mid_rollout_then_resume_ends_with_the_uninterrupted_weights(
    short_run, tmp_path: Path, monkeypatch
) -> None:
    """Fault: resume restored the weights only (Adam, the random streams and the normaliser were dropped)."""
    monkeypatch.chdir(tmp_path)
    original = CurriculumCallback._on_step
    calls = {"n": 0}

    def interrupt_later(self: CurriculumCallback) -> bool:
        calls["n"] += 1
        if calls["n"] == 200:  # mid-rollout (16 env steps each), 6 levels in (of about 340 steps)
            raise KeyboardInterrupt
        return original(self)

    monkeypatch.setattr(CurriculumCallback, "_on_step", interrupt_later)
    with pytest.raises(KeyboardInterrupt):
        train_from_args(list(SHORT_TRAIN))
    (run_dir,) = list((tmp_path / "runs").glob("*/*-smoke"))
    run = RunFolder.open(run_dir)
    assert run.manifest.status.value == "interrupted"
    saved = read_state(run.checkpoints_dir / "interrupted.zip")
    assert saved["episodes_in_progress"] and saved["agent_steps"] == run.manifest.timesteps
    reader = McapLogReader(run.log_path("train.mcap"))
    list(reader.iter_messages())
    assert reader.complete  # closed properly on Ctrl-C

    first_wall = saved["counters"]["wall_s"]  # the first attempt's seconds, at the boundary resumed from
    assert 0 < first_wall <= run.manifest.extra["wall_s"]

    monkeypatch.setattr(CurriculumCallback, "_on_step", original)
    train_from_args([f"resume={run_dir}"])
    manifest = RunFolder.open(run_dir).manifest
    assert manifest.status.value == "completed" and manifest.attempts == 2 and manifest.level == 6
    # The wall time is the run's: the first attempt's seconds to its checkpoint plus the second's.
    assert manifest.extra["wall_s"] >= first_wall + manifest.extra["attempt_wall_s"]
    _assert_same_end(run_dir, short_run)
    _nothing_running(tmp_path / "runs")


def test_kill_9_resumes_from_the_newest_checkpoint_and_keeps_finished_levels(
    short_run, tmp_path: Path
) -> None:
    """Faults: after a kill -9 at level 1, resume re-entered the finished level and overwrote its checkpoint;
    the resumed run printed nothing (30 s without a line); the kill -9 test checked completion only."""
    proc = _herdctl(["train", *SHORT_TRAIN], tmp_path, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        _wait_for(lambda: list(tmp_path.glob("runs/*/*-smoke/checkpoints/level-2-*.zip")), "level 2", proc)
        proc.kill()
        proc.wait(timeout=60)
    finally:
        proc.kill()
    (run_dir,) = list((tmp_path / "runs").glob("*/*-smoke"))
    assert RunFolder.open(run_dir).effective_status == "dead"
    _nothing_running(tmp_path / "runs")
    finished = {p.name: _digest(p) for p in (run_dir / "checkpoints").glob("level-*.zip")}
    assert {"level-1-formation-1.zip", "level-2-formation-2.zip"} <= set(finished)
    newest, newest_state = _newest_checkpoint(run_dir / "checkpoints")
    log_lines = len((run_dir / "herdctl.log").read_text().splitlines())

    resumed = _herdctl(
        ["train", f"resume={run_dir}"], tmp_path, stdout=subprocess.PIPE, stderr=subprocess.STDOUT
    )
    out, _ = resumed.communicate(timeout=600)
    assert resumed.returncode == 0, out
    manifest = RunFolder.open(run_dir).manifest
    assert manifest.status.value == "completed" and manifest.attempts == 2
    # It continued from the newest checkpoint: its name, agent-steps and the level after it.
    start = McapLogReader(run_dir / "logs" / "train-2.mcap").read("/train/run")[0].data
    assert start["resumed_from"] == newest.name
    assert start["agent_steps"] == newest_state["agent_steps"]
    assert start["next_level"] == _next_level(newest_state, newest) + 1
    metrics = [
        flatten_metrics(m.data)
        for m in McapLogReader(run_dir / "logs" / "train-2.mcap").iter_messages("/train/metrics")
    ]
    assert metrics[0]["level"] == _next_level(newest_state, newest) + 1
    assert metrics[0]["agent_steps"] > newest_state["agent_steps"]
    # Finished levels' checkpoints are never rewritten.
    assert all(_digest(run_dir / "checkpoints" / name) == digest for name, digest in finished.items())
    # And it logged as a fresh run does: the console, and herdctl.log appended.
    assert f"resuming {run_dir}" in out and "level 7/7 herding-2" in out
    log_text = (run_dir / "herdctl.log").read_text().splitlines()
    assert len(log_text) > log_lines and any("resuming" in line for line in log_text[log_lines:])
    _assert_same_end(run_dir, short_run)
    _nothing_running(tmp_path / "runs")


# -- signals and the first second ---------------------------------------------------------------------------
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["sigint-in-background", "sigterm"])
def test_a_stop_signal_during_set_up_marks_the_run_interrupted(tmp_path: Path, sig: signal.Signals) -> None:
    """Fault: SIGINT during set-up was ignored for a run started in the background (its handler came with
    training): the run stayed running, its MCAP 0 bytes."""
    proc = _herdctl(
        ["train", *TINY_TRAIN, WORKER_PROCESSES],
        tmp_path,
        ignore_sigint=True,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
    )
    try:
        manifest = _wait_for(lambda: list(tmp_path.glob("runs/*/*-smoke/manifest.json")), "run folder", proc)
        proc.send_signal(sig)
        _, err = proc.communicate(timeout=120)
    finally:
        proc.kill()
    assert proc.returncode == 130, err
    run = RunFolder.open(manifest.parent)
    assert run.manifest.status.value == "interrupted"
    assert run.manifest.level is None  # stopped in its set-up, before the first level
    reader = McapLogReader(run.log_path("train.mcap"))
    assert [m.data["attempt"] for m in reader.read("/train/run")] == [1]
    assert reader.complete  # closed properly
    _nothing_running(tmp_path / "runs")


def test_kill_9_in_the_first_second_leaves_a_readable_log(tmp_path: Path) -> None:
    """Fault: a kill -9 in the first seconds left a 0-byte train.mcap."""
    proc = _herdctl(
        ["train", *TINY_TRAIN, WORKER_PROCESSES],
        tmp_path,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:
        manifest = _wait_for(lambda: list(tmp_path.glob("runs/*/*-smoke/manifest.json")), "run folder", proc)
        time.sleep(1.0)
        proc.kill()
        proc.wait(timeout=60)
    finally:
        proc.kill()
    log = manifest.parent / "logs" / "train.mcap"
    reader = McapLogReader(log)
    start = reader.read("/train/run")
    assert log.stat().st_size > 0 and [m.data["attempt"] for m in start] == [1]
    assert reader.complete is False  # cut short, and read up to its last chunk
    assert RunFolder.open(manifest.parent).effective_status == "dead"
    _nothing_running(tmp_path / "runs")


# -- bad files and sizes: refused before any folder ---------------------------------------------------------
def _cut(path: Path, to: Path) -> Path:
    to.write_bytes(path.read_bytes()[: path.stat().st_size // 2])
    return to


@pytest.mark.parametrize(
    ("make", "extra", "message"),
    [
        (lambda ckpt, tmp: tmp / "missing.zip", [], r"does not exist"),
        (lambda ckpt, tmp: _cut(ckpt, tmp / "cut.zip"), [], r"damaged"),
        (lambda ckpt, tmp: ckpt, ["env.cattle.count=32"], r"another observation layout"),
        (lambda ckpt, tmp: ckpt, ["algo.actor_net=[16]"], r"networks do not fit .*algo.actor_net=\[16\]"),
    ],
    ids=["missing", "damaged", "other-layout", "other-networks"],
)
def test_a_bad_init_from_is_refused_before_any_folder(
    tiny_run, tmp_path: Path, monkeypatch, make, extra, message
):
    """Fault: a bad init_from made a failed run folder each time."""
    checkpoint = make(Path(tiny_run.output_dir) / "checkpoints" / "level-2-formation-2.zip", tmp_path)
    monkeypatch.chdir(tmp_path)
    with pytest.raises(HerdctlError, match=message) as caught:
        train_from_args([*TINY_TRAIN, f"init_from={checkpoint}", *extra])
    assert "\n" not in str(caught.value)
    assert not (tmp_path / "runs").exists()


def test_an_eval_whose_checkpoint_does_not_fit_leaves_no_folder(tiny_run, tmp_path: Path) -> None:
    """Fault: eval run=<checkpoint> env.cattle.count=32 left an eval folder marked running forever."""
    run_dir = Path(shutil.copytree(tiny_run.output_dir, tmp_path / "run"))
    # Other tests may have evaluated the shared run already: what counts is that this one adds nothing.
    before = sorted(p.name for p in (run_dir / "evals").glob("*"))
    with pytest.raises(CheckpointError, match="another observation layout"):
        evaluate([f"run={run_dir / 'checkpoints' / 'final.zip'}", "env.cattle.count=32", *SMALL_EVAL])
    assert sorted(p.name for p in (run_dir / "evals").glob("*")) == before
    _nothing_running(tmp_path)


def test_a_world_too_big_for_memory_is_refused_in_one_line(tmp_path: Path, monkeypatch) -> None:
    """Fault: env.cattle.count=100000 was accepted (a 200,049-value observation, an O(n^2) spawn, no first
    update in 60 s and no warning)."""
    from herdctl.train.checks import validate_training

    monkeypatch.chdir(tmp_path)
    big = [*TINY_TRAIN, "env.cattle.count=100000", "algo.n_worlds=256"]
    with pytest.raises(ConfigError, match=r"needs an estimated [\d.]+ GiB .*more than the limit") as caught:
        train_from_args(big)
    assert "\n" not in str(caught.value) and "memory_limit_gb" in str(caught.value)
    with pytest.raises(ConfigError, match=r"than the limit of 0.01 GiB \(memory_limit_gb=0.01\)"):
        train_from_args([*TINY_TRAIN, "memory_limit_gb=0.01"])  # the limit can be set either way
    validate_training(compose([*big, "memory_limit_gb=1000000"]))  # ... and an override lets it through
    with pytest.raises(ConfigError, match=r"this evaluation needs an estimated"):
        evaluate(["controller=cbf", "env.cattle.count=100000"])
    assert not (tmp_path / "runs").exists()


# -- report and eval arguments ------------------------------------------------------------------------------
def test_a_report_of_several_folders_goes_under_runs(tiny_evals, tmp_path: Path, monkeypatch) -> None:
    """Fault: herdctl report with several folders wrote reports/ into the working directory (so every later
    manifest of that checkout recorded git_dirty: true)."""
    from herdctl.cli import main

    a, b = tiny_evals["rl"], tiny_evals["cbf"]
    work = tmp_path / "checkout"
    work.mkdir()
    monkeypatch.chdir(work)
    assert main(["report", str(a), str(b)]) == 0
    assert [p.name for p in work.iterdir()] == ["runs"]  # runs/ is ignored by git; nothing else is made
    (report,) = list((work / "runs" / "reports").glob("*/report.html"))
    assert report.stat().st_size > 0


def test_eval_records_its_overrides_and_refuses_what_it_cannot_honour(tiny_run, tmp_path: Path) -> None:
    """Faults: eval manifests recorded overrides: []; eval hydra.run.dir=... was silently ignored;
    eval run=<run> obs=default failed with "unknown key obs.a"."""
    args = ["controller=cbf", *SMALL_EVAL]
    folder = evaluate([*args, f"out={tmp_path / 'cbf'}"])
    assert list(RunFolder.open(folder).manifest.overrides) == args
    with pytest.raises(ConfigError, match=r"hydra.run.dir=x: eval takes no hydra\.\* keys.*out=") as caught:
        evaluate([*args, "hydra.run.dir=x"])
    assert "\n" not in str(caught.value)
    run_dir = Path(tiny_run.output_dir)
    # A group override on run= recomposes that group; the trained run's other groups stay.
    trained = plan_training(RunFolder.open(run_dir).load_config()).config
    plan = plan_evaluation([f"run={run_dir}", "obs=default", "reward.weights.centroid=0.5", *SMALL_EVAL])
    assert plan.config["obs"] == to_container(compose(["obs=default"]))["obs"] != trained["obs"]
    assert plan.config["env"] == trained["env"]
    assert plan.config["reward"]["weights"] == {**trained["reward"]["weights"], "centroid": 0.5}
    # The learned policy cannot read another observation: one line, before any folder.
    copy = Path(shutil.copytree(run_dir, tmp_path / "run"))
    before = sorted(p.name for p in (copy / "evals").glob("*"))  # other tests may have evaluated the run
    with pytest.raises(CheckpointError, match="another observation layout"):
        evaluate([f"run={copy}", "obs=default", *SMALL_EVAL])
    with pytest.raises(ConfigError, match=r"\+experiment=paper.*group 'experiment'"):
        plan_evaluation([f"run={run_dir}", "+experiment=paper", *SMALL_EVAL])
    assert sorted(p.name for p in (copy / "evals").glob("*")) == before
    _nothing_running(tmp_path)
