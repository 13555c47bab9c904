"""Shared fixtures: small configs that keep the suite fast, and real run, evaluation and sweep folders
written once per test session by herdctl's own writers (``herdctl train``, ``herdctl eval``, a sweep), for
the tests that read such folders (the report's, the faults', the evaluation's).

Those folders are built once per test session, not once per xdist worker: the first worker to need one
builds it under a file lock in the session's shared temporary folder and the other reads it (pytest-xdist's
recipe, https://pytest-xdist.readthedocs.io/en/stable/how-to.html#making-session-scoped-fixtures-execute-only-once).
So both workers read them at once: tests must not change them (copy a folder to ``tmp_path`` first, to
damage it on purpose or to write into it, as an evaluation of a run does).
"""

from __future__ import annotations

import dataclasses
import json
import os
import shutil
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import pytest
from filelock import FileLock

from herdctl.config.schema import WorldConfig

# -- scheduling over xdist workers (pyproject addopts: -n 2 --dist loadgroup) ---------------------------
# Every test gets an xdist group, and a group runs on one worker, so that its module fixtures are made once:
# by default its file (as --dist loadfile would); the tests that read the session's evaluation, resumed-run
# and sweep folders (REAL_FOLDERS) one group across files, so that one worker builds those (see built_once)
# while the other runs tests that do not wait for them; and the tests of SPREAD_FILES one group each (long
# trainings that share no module fixture), so that two workers share them. Groups then start longest first
# (SLOW_FIRST, from the suite's --durations on this machine), so that no long group is left to the end while
# the other worker idles; the real folders' group first, since other files' tests wait for its tiny run.
REAL_FOLDERS = frozenset({"tiny_evals", "resumed_run", "tiny_sweep"})
REAL_FOLDERS_GROUP = "real-folders"
SPREAD_FILES = frozenset({"test_faults.py"})
SLOW_FIRST = (
    REAL_FOLDERS_GROUP,
    "test_faults.py",
    "test_benchmark.py",
    "test_train_run.py",
    "test_sweep.py",
    "test_periodic_eval.py",
    "test_cattle_presets.py",
    "test_env_shards.py",
    "test_shield.py",
    "test_cbf.py",
    "test_train_imitation.py",
)


def _group(item: pytest.Item) -> str:
    if REAL_FOLDERS & set(getattr(item, "fixturenames", ())):
        return REAL_FOLDERS_GROUP
    if item.path.name in SPREAD_FILES:  # the test's id, without the brackets xdist reads as a parameter's
        return item.nodeid.replace("[", "(").replace("]", ")")
    return item.path.name


def _rank(group: str, item: pytest.Item) -> int:
    name = group if group in (REAL_FOLDERS_GROUP, item.path.name) else item.path.name
    return SLOW_FIRST.index(name) if name in SLOW_FIRST else len(SLOW_FIRST)


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """Mark each test with its xdist group, and run the slow groups first (a stable sort: the tests of a
    file stay in their order, and a file's tests together)."""
    ranks = {}
    for item in items:
        group = _group(item)
        item.add_marker(pytest.mark.xdist_group(group))
        ranks[item.nodeid] = _rank(group, item)
    items.sort(key=lambda item: ranks[item.nodeid])


@pytest.fixture
def world_config() -> WorldConfig:
    """The paper's default world (16 cows, 4-12 drones, kinematic backend, 60 Hz)."""
    return WorldConfig()


# A training run small enough for the suite: the whole 7-level curriculum in a few seconds. One torch
# thread and one env process: the suite runs two xdist workers on two cores, where a second thread for
# networks this small only waits for a core (it doubled a short run's CPU seconds), and a second process for
# two worlds costs more in messages than it steps (the tiny run took 35 s against 43-55 s with two, and 25 %
# less CPU, 2026-12-16). The runs that faults stop and resume (WORKER_PROCESSES below) keep two.
TINY_TRAIN = (
    "+experiment=smoke",
    "algo.n_worlds=2",
    "algo.n_steps=16",
    "algo.batch_size=256",
    "curriculum.budget_scale=0.0003",
    "train.checkpoint_every=1500",
    "algo.torch_threads=1",
    "algo.env_processes=1",
)
# The worlds in two processes (the configured default), for the runs that faults stop, kill and resume, so
# that those go through the env worker process too (the same weights either way: test_train_run.py).
WORKER_PROCESSES = "algo.env_processes=2"

# An evaluation small enough for the suite: 2 drone counts x 4 episodes of 6 s, the first 2 of each count
# with their scenes recorded (herdctl eval's protocol otherwise).
TINY_EVAL = (
    "eval.drone_counts=[4,8]",
    "eval.episodes=4",
    "eval.episode_seconds=6",
    "eval.trajectory_episodes=2",
)

# Evaluation during training, for the runs that log /train/eval: every 1000 agent-steps, 2 episodes of 2 s
# at 4 and 8 drones (herdctl.train.periodic_eval).
TINY_PERIODIC_EVAL = (
    "train.eval.every=1000",
    "train.eval.episodes=2",
    "train.eval.episode_seconds=2",
    "train.eval.drone_counts=[4,8]",
)


@contextmanager
def working_directory(path: Path) -> Iterator[None]:
    """Run the body in ``path`` (herdctl writes ``runs/`` under the working directory)."""
    cwd = os.getcwd()
    os.chdir(path)
    try:
        yield
    finally:
        os.chdir(cwd)


def built_once(tmp_path_factory: pytest.TempPathFactory, name: str, build: Callable[[Path], Any]) -> Any:
    """``build(folder)`` once per test session, its value (JSON) for every caller in every xdist worker.

    Under xdist, ``folder`` is ``name`` in the session's temporary root (the parent of each worker's own),
    and a file lock beside it makes the first worker that asks build it while the other waits, then reads
    the value that it left in ``<name>.json``. A build that failed (no ``.json``) is redone by the next
    caller. Without xdist, ``folder`` is a fresh temporary folder.

    :param tmp_path_factory: pytest's session temporary folders
    :param name: the folder's name, unique among the session's shared folders
    :param build: makes its outputs under the (empty) folder it is given and returns a JSON-able value
    :return: what ``build`` returned, through JSON under xdist
    """
    if os.environ.get("PYTEST_XDIST_WORKER") is None:
        return build(tmp_path_factory.mktemp(name))
    root = tmp_path_factory.getbasetemp().parent
    folder, done = root / name, root / f"{name}.json"
    with FileLock(root / f"{name}.lock"):
        if done.is_file():
            return json.loads(done.read_text())
        shutil.rmtree(folder, ignore_errors=True)  # what a failed build left
        folder.mkdir()
        value = build(folder)
        done.write_text(json.dumps(value))
    return value


@pytest.fixture(scope="session")
def tiny_run(tmp_path_factory: pytest.TempPathFactory):
    """One tiny training run (its job outcome), trained once per test session in a temporary runs/ root, its
    metrics also in SB3's TensorBoard and CSV formats (train.log.formats)."""
    from herdctl.config.hydra import JobOutcome

    def build(folder: Path) -> dict[str, Any]:
        from herdctl.train.launch import train_from_args

        with working_directory(folder):
            (outcome,) = train_from_args([*TINY_TRAIN, "train.log.formats=[mcap,tensorboard,csv]"])
        return dataclasses.asdict(outcome)

    return JobOutcome(**built_once(tmp_path_factory, "tiny-run", build))


@pytest.fixture(scope="session")
def tiny_evals(tiny_run, tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """Evaluation folders written by ``herdctl eval`` (:data:`TINY_EVAL`, all on the same scenarios):
    ``rl``, the tiny run's final policy; ``cbf``, the CBF baseline; ``rl-level2``, the same controller from
    another checkpoint (the run's level-2 one), as a second training seed's folder would be."""
    run_dir = Path(tiny_run.output_dir)
    level2 = run_dir / "checkpoints" / "level-2-formation-2.zip"

    def build(root: Path) -> dict[str, str]:
        from herdctl.evaluate.command import evaluate

        return {
            "rl": str(evaluate([f"run={run_dir}", *TINY_EVAL, f"out={root / 'rl'}"])),
            "cbf": str(evaluate(["controller=cbf", *TINY_EVAL, f"out={root / 'cbf'}"])),
            "rl-level2": str(evaluate([f"run={level2}", *TINY_EVAL, f"out={root / 'rl-level2'}"])),
        }

    return {name: Path(folder) for name, folder in built_once(tmp_path_factory, "tiny-evals", build).items()}


# A short training: the smoke curriculum x 0.00005 (about 1/6 of TINY_TRAIN's agent-steps), seed 3, no
# evaluation during training. The short_run fixture; the fault tests' interrupted runs must end as it does.
SHORT_TRAIN = (
    *TINY_TRAIN,
    "seed=3",
    "curriculum.budget_scale=0.00005",
    WORKER_PROCESSES,
    "train.eval.every=0",
)


@pytest.fixture(scope="session")
def short_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """:data:`SHORT_TRAIN` trained once, uninterrupted (its run folder): the reference that a run stopped
    and resumed must end at, and the run without evaluation that one with it must train like."""

    def build(root: Path) -> str:
        from herdctl.train.launch import train_from_args

        with working_directory(root):
            (outcome,) = train_from_args(list(SHORT_TRAIN))
        return outcome.output_dir

    return Path(built_once(tmp_path_factory, "short-run", build))


# The resumed run's training: short (the smoke curriculum x 0.00005), seed 3, with periodic evaluation:
# tests/test_periodic_eval.py's run, whose resume test also stops it at its 330th env step.
RESUMED_TRAIN = (
    *TINY_TRAIN,
    "seed=3",
    "curriculum.budget_scale=0.00005",
    WORKER_PROCESSES,
    *TINY_PERIODIC_EVAL,
)


@pytest.fixture(scope="session")
def resumed_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A run folder as a kill -9 and ``herdctl train resume=...`` leave it: :data:`RESUMED_TRAIN` stopped
    late in its run, its ``interrupted.zip`` removed (a kill -9 writes none), then resumed from its last
    periodic checkpoint to the end. So it has two attempts (``train.mcap``, ``train-2.mcap``), the second
    repeating the updates and the /train/eval points the first made after that checkpoint."""

    def build(root: Path) -> str:
        return str(interrupt_and_resume(list(RESUMED_TRAIN), root))

    return Path(built_once(tmp_path_factory, "resumed-run", build))


def interrupt_and_resume(args: list[str], root: Path, at_step: int = 330) -> Path:
    """Train ``args`` in ``root``, stopped at its ``at_step``-th env step as a kill -9 would leave it (the
    ``interrupted.zip`` a Ctrl-C writes removed), then resumed to the end; the run folder."""
    from herdctl.train.callback import CurriculumCallback
    from herdctl.train.launch import train_from_args

    original = CurriculumCallback._on_step
    calls = {"n": 0}

    def interrupt_later(self: CurriculumCallback) -> bool:
        calls["n"] += 1
        if calls["n"] == at_step:
            raise KeyboardInterrupt
        return original(self)

    with working_directory(root), pytest.MonkeyPatch.context() as patch:
        patch.setattr(CurriculumCallback, "_on_step", interrupt_later)
        with pytest.raises(KeyboardInterrupt):
            train_from_args(args)
    (run_dir,) = list((root / "runs").glob("*/*-smoke"))
    (run_dir / "checkpoints" / "interrupted.zip").unlink()
    with working_directory(root):
        train_from_args([f"resume={run_dir}"])
    return run_dir


# A sweep's jobs: the smoke experiment cut short, one torch thread per job (two jobs share the 2 cores).
SWEEP_JOB = (
    *TINY_TRAIN,
    "curriculum.budget_scale=0.00005",
    "train.trajectory_every=0",
    "algo.torch_threads=1",
)
SWEEP_FAILURE = "ConfigError: drones.min=8 is out of range: allowed <= drones.max (4)"


@pytest.fixture(scope="session")
def tiny_sweep(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A sweep folder written by ``herdctl train -m ... seed=0,1`` (joblib: jobs ``0/`` and ``1/``, one
    configuration, two seeds), its ``sweep.json`` rewritten by the same writer with a third job that failed
    in its set-up (seed 2, :data:`SWEEP_FAILURE`) and so left no run folder, as a sweep's failing job does."""

    def build(root: Path) -> str:
        from herdctl.config.hydra import JobOutcome
        from herdctl.train.launch import train_from_args, write_sweep_index

        with working_directory(root):
            outcomes = train_from_args(["-m", *SWEEP_JOB, "seed=0,1"])
        folder = Path(outcomes[0].output_dir).parent
        failed = JobOutcome(overrides=["seed=2"], output_dir=str(folder / "2"), ok=False, error=SWEEP_FAILURE)
        write_sweep_index([*outcomes, failed])
        return str(folder)

    return Path(built_once(tmp_path_factory, "tiny-sweep", build))


def cut_file(path: Path, fraction: float, to: Path | None = None) -> Path:
    """Cut a file to ``fraction`` of its bytes, as a killed writer leaves it (in place, or into ``to``)."""
    data = path.read_bytes()
    target = to or path
    target.write_bytes(data[: int(len(data) * fraction)])
    return target
