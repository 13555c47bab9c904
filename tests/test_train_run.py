"""herdctl train end to end: run folder, checkpoints, MCAP logs, resume, determinism and bad input.

Kill -9, Ctrl-C mid-rollout and the resumes after them are in tests/test_faults.py."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import torch as th
from conftest import TINY_TRAIN, WORKER_PROCESSES, working_directory
from stable_baselines3 import PPO

from herdctl.config.hydra import compose
from herdctl.errors import ConfigError, HerdctlError
from herdctl.tracking import McapLogReader, RunFolder, RunFolderError, flatten_metrics
from herdctl.tracking.checkpoint import CheckpointError, read_state
from herdctl.train.curriculum import PromotionTracker
from herdctl.train.launch import resume, train_from_args
from herdctl.train.plan import plan_training
from herdctl.train.trainer import Trainer

LEVELS = ["formation-1", "formation-2", "formation-3", "approach-1", "approach-2", "herding-1", "herding-2"]


def test_a_run_folder_holds_manifest_config_checkpoints_and_logs(tiny_run) -> None:
    run = RunFolder.open(tiny_run.output_dir)
    m = run.manifest
    assert m.status.value == "completed" and m.level == 6 and m.level_name == "herding-2"
    assert m.seed == 0 and m.git_revision and m.herdctl_version and m.started_at and m.ended_at
    assert "+experiment=smoke" in m.overrides
    assert (run.path / ".hydra" / "config.yaml").is_file()
    names = {p.name for p in run.checkpoints_dir.glob("*.zip")}
    assert {f"level-{k + 1}-{name}.zip" for k, name in enumerate(LEVELS)} <= names
    assert "final.zip" in names
    assert 1 <= sum(n.startswith("herdctl_") for n in names) <= 3  # periodic, the newest kept
    state = read_state(run.checkpoints_dir / "level-4-approach-1.zip")
    assert state["level"] == 3 and state["level_name"] == "approach-1" and state["agent_steps"] > 0
    assert state["config"]["seed"] == 0


def test_train_mcap_has_metrics_per_update_and_trajectories(tiny_run) -> None:
    reader = McapLogReader(Path(tiny_run.output_dir) / "logs" / "train.mcap")
    metrics = [flatten_metrics(m.data) for m in reader.iter_messages("/train/metrics")]
    assert reader.complete
    assert sorted({m["level"] for m in metrics}) == list(range(1, 8))
    levels = [m["level"] for m in metrics]
    assert levels == sorted(levels)  # the curriculum only moves forward
    for key in (
        "reward/centroid",
        "reward/drone_drone",
        "reward/drone_cattle",
        "success_rate",
        "collisions",
        "agent_steps_per_s",
        "episode_return",
    ):
        assert key in metrics[-1]
    # the return per drone of the episodes that ended: logged where any did, null where none did
    ended = [m for m in metrics if m["episodes"]]
    assert ended and all(isinstance(m["episode_return"], float) for m in ended)
    assert all(m["episode_return"] is None for m in metrics if not m["episodes"])
    # and their mean length in seconds, within (0, the longest episode the tiny run's levels allow]
    plan = plan_training(compose(list(TINY_TRAIN)))
    longest = max(task.termination.episode_seconds for task in plan.tasks)
    assert all(0.0 < m["episode_seconds"] <= longest + 1e-9 for m in ended)
    assert all(m["episode_seconds"] is None for m in metrics if not m["episodes"])
    steps = [m["agent_steps"] for m in metrics]
    assert steps == sorted(steps) and steps[-1] > steps[0]
    topics = reader.topic_counts()
    episodes = [t for t in topics if t.startswith("/train/episodes/")]
    assert episodes  # smoke logs every episode of world 0
    times = [m.log_time_ns for m in reader.iter_messages(episodes[0])]
    assert len(times) >= 2 and all(b > a for a, b in zip(times, times[1:], strict=False))  # played in order


def test_tensorboard_and_csv_hold_every_metric_at_agent_steps(tiny_run) -> None:
    """train.log.formats=[mcap,tensorboard,csv] (the tiny run's): read with tensorboard's own reader and the
    csv module, every metric of /train/metrics is there, at the same agent-steps, never SB3's padded count."""
    import csv

    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    run_dir = Path(tiny_run.output_dir)
    reader = McapLogReader(run_dir / "logs" / "train.mcap")
    metrics = [flatten_metrics(m.data) for m in reader.iter_messages("/train/metrics")]
    acc = EventAccumulator(str(run_dir / "logs" / "tensorboard"))
    acc.Reload()
    tags = set(acc.Tags()["scalars"])
    for tag in (
        "reward/centroid",
        "reward/drone_drone",
        "train/effectiveness",
        "train/success_rate",
        "train/collisions",
        "endings/collision",
        "loss/value_loss",
        "loss/entropy_loss",
        "loss/approx_kl",
        "loss/explained_variance",
        "train/eta_s",
    ):
        assert tag in tags, tag
    steps = [m["agent_steps"] for m in metrics]
    assert [e.step for e in acc.Scalars("train/success_rate")] == steps
    num_timesteps = PPO.load(run_dir / "checkpoints" / "final.zip", device="cpu").num_timesteps
    assert steps[-1] < num_timesteps  # SB3 counts padded slots too; herdctl's axis is agent-steps
    sb3 = [m.data for m in McapLogReader(run_dir / "logs" / "train.mcap").iter_messages("/train/sb3")]
    assert sb3 and all("agent_steps" in m and "step" not in m for m in sb3)
    assert not any({"fps", "total_timesteps"} & set(m.get("time", {})) for m in sb3)
    with open(run_dir / "logs" / "train.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert [int(float(r["train/agent_steps"])) for r in rows] == steps
    rates = [float(r["train/success_rate"]) for r in rows]
    assert rates == pytest.approx([m["success_rate"] for m in metrics])
    assert {"reward/centroid", "loss/value_loss"} <= set(rows[0])


def test_a_curriculum_level_uses_its_overrides() -> None:
    plan = plan_training(
        compose([*TINY_TRAIN, "curriculum=paper", "reward=paper", "curriculum.episode_scale=1"])
    )
    formation, herding = plan.tasks[0], plan.tasks[-2]
    assert (formation.drones.min, formation.drones.max) == (4, 4)
    assert formation.reward.weights.centroid == 0.0 and formation.termination.episode_seconds == 40
    assert herding.drones.max == 12 and herding.termination.episode_seconds == 80
    assert plan.tasks[-1].termination.episode_seconds == 40  # herding-2: the authors' 40 s
    ring = plan_training(compose([*TINY_TRAIN, "curriculum.episode_scale=1.0"]))  # the default: ring
    assert [t.termination.episode_seconds for t in ring.tasks] == [30, 30, 30, 40, 40, 80, 80]
    smoke = plan_training(compose(list(TINY_TRAIN)))  # the smoke experiment shortens every episode
    assert [t.termination.episode_seconds for t in smoke.tasks] == pytest.approx([3, 3, 3, 4, 4, 8, 8])
    assert all((t.drones.min, t.drones.max) == (4, 12) for t in ring.tasks)
    assert [lv.success.min_effectiveness for lv in ring.curriculum.levels][-2:] == [70, 90]
    # The run's own drone range caps every level's (so a sweep over drones.max is honoured).
    capped = plan_training(compose([*TINY_TRAIN, "drones.max=8"]))
    assert max(t.drones.max for t in capped.tasks) == 8


def _final_weights(folder: Path, seed: int, *overrides: str) -> list[th.Tensor]:
    """The final weights of the smoke run cut to ~1/6 of the tiny budget, trained in ``folder``."""
    folder.mkdir()
    with working_directory(folder):
        (outcome,) = train_from_args(
            [*TINY_TRAIN, f"seed={seed}", "curriculum.budget_scale=0.00005", *overrides]
        )
    model = PPO.load(Path(outcome.output_dir) / "checkpoints" / "final.zip", device="cpu")
    return [p.detach().clone() for p in model.policy.parameters()]


THREE_WORLDS = ("algo.n_worlds=3",)


@pytest.fixture(scope="module")
def seed3_in_process(tmp_path_factory: pytest.TempPathFactory) -> list[th.Tensor]:
    """Seed 3, three worlds stepped in this process: the reference of the determinism tests."""
    return _final_weights(tmp_path_factory.mktemp("seed3") / "one", 3, "algo.env_processes=1", *THREE_WORLDS)


def test_same_seed_same_weights_and_another_seed_differs(seed3_in_process, tmp_path: Path) -> None:
    """The same seed trains the same weights bit for bit: asserted by the worker-process test below, whose
    three runs of seed 3 (one in process, two sharded) must agree, so that a second identical run here
    would assert nothing more. Another seed must give other weights."""
    other = _final_weights(tmp_path / "c", 4, "algo.env_processes=1", *THREE_WORLDS)
    assert not all(th.equal(x, y) for x, y in zip(seed3_in_process, other, strict=True))


def test_env_worker_processes_train_the_same_weights_bit_for_bit(seed3_in_process, tmp_path: Path) -> None:
    """Sharding the worlds over processes is a speed setting only (herdctl.env.shards); with the run in
    process, these are three separate trainings of seed 3, so also the same-seed determinism check."""
    two = _final_weights(tmp_path / "two", 3, "algo.env_processes=2", *THREE_WORLDS)
    three = _final_weights(tmp_path / "three", 3, "algo.env_processes=3", *THREE_WORLDS)
    assert all(th.equal(x, y) for x, y in zip(seed3_in_process, two, strict=True))
    assert all(th.equal(x, y) for x, y in zip(seed3_in_process, three, strict=True))


def _signal_after_first_level(tmp_path: Path, sig: signal.Signals) -> tuple[Path, int]:
    """Train the tiny config in a subprocess, send ``sig`` once level 1's checkpoint exists; the run
    folder and the exit code."""
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    args = [
        sys.executable,
        "-m",
        "herdctl.cli",
        "train",
        *TINY_TRAIN,
        WORKER_PROCESSES,
        "curriculum.budget_scale=0.0008",
    ]
    proc = subprocess.Popen(args, cwd=tmp_path, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline:
            found = list(tmp_path.glob("runs/*/*-smoke/checkpoints/level-1-*.zip"))
            if found:
                break
            time.sleep(0.05)
        else:
            pytest.fail("the training process wrote no level checkpoint within 120 s")
        os.kill(proc.pid, sig)
        code = proc.wait(timeout=60)
    finally:
        proc.kill()
        proc.wait(timeout=30)
    return found[0].parent.parent, code


def test_sigterm_stops_like_ctrl_c(tmp_path: Path) -> None:
    """A scheduler's stop (SIGTERM) checkpoints, closes the log and marks the run interrupted."""
    run_dir, code = _signal_after_first_level(tmp_path, signal.SIGTERM)
    assert code == 130
    assert RunFolder.open(run_dir).manifest.status.value == "interrupted"
    assert (run_dir / "checkpoints" / "interrupted.zip").is_file()
    reader = McapLogReader(run_dir / "logs" / "train.mcap")
    list(reader.iter_messages())
    assert reader.complete  # closed properly


@pytest.mark.parametrize(
    ("override", "message"),
    [
        ("algo.nonsense=1", r"Could not override 'algo.nonsense'"),
        ("drones.min=9", r"drones.min=9 is out of range: allowed <= drones.max \(8\)"),
        ("curriculum.start_level=7", r"curriculum.start_level=7 is out of range"),
        ("algo.n_epochs=abc", r"algo.n_epochs='abc' has the wrong type: expected an integer"),
        ("algo.gamma=1.5", r"algo.gamma=1.5 is out of range: allowed \(0, 1\]"),
    ],
)
def test_bad_config_is_named_and_leaves_no_run_folder(tmp_path: Path, monkeypatch, override, message) -> None:
    monkeypatch.chdir(tmp_path)
    extra = ["drones.max=8"] if override.startswith("drones.min") else []
    with pytest.raises(ConfigError, match=message):
        train_from_args([*TINY_TRAIN, *extra, override])
    assert not (tmp_path / "runs").exists()


def test_resume_refuses_what_is_not_a_resumable_run(tmp_path: Path, tiny_run) -> None:
    with pytest.raises(RunFolderError, match="does not exist"):
        resume(tmp_path / "nowhere")
    (tmp_path / "plain").mkdir()
    with pytest.raises(RunFolderError):
        resume(tmp_path / "plain")
    with pytest.raises(RunFolderError, match="completed"):
        resume(tiny_run.output_dir)
    with pytest.raises(HerdctlError, match="takes no other arguments"):
        train_from_args([f"resume={tiny_run.output_dir}", "seed=1"])


def test_a_run_starts_at_any_level_from_any_checkpoint_and_stops_at_another(
    tmp_path: Path, monkeypatch, tiny_run
) -> None:
    """One training for both: start at level 5 (curriculum.start_level=4) from the level-2 checkpoint, stop
    after level 6 (curriculum.stop_level=5); the levels cut to 1/6 of the tiny budget (a few updates each)."""
    monkeypatch.chdir(tmp_path)
    start = Path(tiny_run.output_dir) / "checkpoints" / "level-2-formation-2.zip"
    levels = ["curriculum.start_level=4", "curriculum.stop_level=5", "curriculum.budget_scale=0.00005"]
    args = [*TINY_TRAIN, f"init_from={start}", *levels]
    (outcome,) = train_from_args(args)
    run = RunFolder.open(outcome.output_dir)
    names = sorted(p.name for p in run.checkpoints_dir.glob("level-*.zip"))
    assert names == ["level-5-approach-2.zip", "level-6-herding-1.zip"]  # levels 1-4 skipped, 7 not trained
    assert run.manifest.status.value == "completed" and run.manifest.level == 5
    reader = McapLogReader(run.log_path("train.mcap"))
    assert {flatten_metrics(m.data)["level"] for m in reader.iter_messages("/train/metrics")} == {5, 6}
    assert read_state(run.checkpoints_dir / "final.zip")["next_level"] == 6
    # The weights started from the checkpoint's, not from a fresh initialisation.
    fresh = Trainer(plan_training(compose([*TINY_TRAIN, "curriculum.start_level=4"])), run)
    warm = Trainer(plan_training(compose([*TINY_TRAIN, "curriculum.start_level=4"])), run, init_from=start)
    given = PPO.load(start, device="cpu").policy.state_dict()
    assert all(th.equal(given[k], v) for k, v in warm.model.policy.state_dict().items())
    assert not all(th.equal(given[k], v) for k, v in fresh.model.policy.state_dict().items())
    with pytest.raises(CheckpointError, match="does not exist"):
        Trainer(plan_training(compose(list(TINY_TRAIN))), run, init_from=tmp_path / "missing.zip")


def test_damaged_checkpoints_are_clear_errors(tmp_path: Path, tiny_run) -> None:
    good = Path(tiny_run.output_dir) / "checkpoints" / "final.zip"
    cut = tmp_path / "cut.zip"
    cut.write_bytes(good.read_bytes()[: good.stat().st_size // 2])
    with pytest.raises(CheckpointError, match="damaged"):
        read_state(cut)
    with pytest.raises(CheckpointError, match="does not exist"):
        read_state(tmp_path / "none.zip")
    other = tmp_path / "other.zip"
    import zipfile

    with zipfile.ZipFile(other, "w") as z:
        z.writestr("hello.txt", "hi")
    with pytest.raises(CheckpointError, match="not a complete herdctl checkpoint"):
        read_state(other)


def test_tracker_state_is_saved_with_each_checkpoint(tiny_run) -> None:
    state = read_state(Path(tiny_run.output_dir) / "checkpoints" / "level-2-formation-2.zip")
    assert state["tracker"] is None and state["next_level"] == 2  # the next level starts its own tally
    tracker = PromotionTracker(plan_training(compose(list(TINY_TRAIN))).curriculum.levels[1].promotion)
    tracker.load_state(state["finished_level_tally"])
    assert tracker.budget_spent or tracker.mastered
    assert np.isfinite(state["return_rms"]["var"])
    assert json.dumps(state["observation_layout"])
