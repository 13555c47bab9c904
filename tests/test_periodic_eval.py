"""Evaluation during training (train.eval, herdctl.train.periodic_eval): when it runs, on what, best.zip,
that it leaves training's weights alone, resume, and bad config values."""

from __future__ import annotations

import random
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
import pytest
import torch as th
from conftest import SHORT_TRAIN, TINY_TRAIN, WORKER_PROCESSES, interrupt_and_resume, working_directory
from stable_baselines3 import PPO
from stable_baselines3.common.save_util import load_from_zip_file

from herdctl.config.hydra import compose
from herdctl.control.learned import LearnedController
from herdctl.errors import ConfigError
from herdctl.protocol.episodes import episode_rows
from herdctl.protocol.play import run_protocol
from herdctl.tracking import McapLogReader, RunFolder, flatten_metrics
from herdctl.tracking.checkpoint import read_state
from herdctl.tracking.formats import TRAIN_EVAL
from herdctl.train.launch import train_from_args
from herdctl.train.periodic_eval import PeriodicEvaluator
from herdctl.train.plan import plan_training
from herdctl.train.trainer import Trainer

EVERY = 1000
EVAL = (
    f"train.eval.every={EVERY}",
    "train.eval.episodes=2",
    "train.eval.episode_seconds=2",
    "train.eval.drone_counts=[4,8]",
)
RUN = (*TINY_TRAIN, "seed=3", "curriculum.budget_scale=0.00005", WORKER_PROCESSES)


def _score(policy: Any) -> float:
    """A stand-in effectiveness at 8 drones, a function of the weights alone (so the same after a resume)
    that varies from point to point, its best not the first in this test's run (seed 3)."""
    first = next(iter(policy.parameters()))
    return float(np.clip(100.0 * (1.0 + first.detach().double().sum().item()), 0.0, 100.0))


def _record_boundaries(monkeypatch: pytest.MonkeyPatch) -> list[int]:
    """The agent-steps of every rollout boundary the runs pass."""
    seen: list[int] = []
    real = Trainer.at_rollout_boundary

    def at_rollout_boundary(self: Trainer) -> None:
        seen.append(int(self.state["agent_steps"]))
        real(self)

    monkeypatch.setattr(Trainer, "at_rollout_boundary", at_rollout_boundary)
    return seen


def _score_evaluations(monkeypatch: pytest.MonkeyPatch) -> list[tuple[dict[str, th.Tensor], float]]:
    """Every evaluation's policy weights and stand-in score; the real evaluation still runs (its other
    figures are logged as they are)."""
    calls: list[tuple[dict[str, th.Tensor], float]] = []
    real = PeriodicEvaluator.evaluate

    def evaluate(self: PeriodicEvaluator, policy: Any):
        point = real(self, policy)
        score = _score(policy)
        calls.append(({k: v.detach().clone() for k, v in policy.state_dict().items()}, score))
        point.effectiveness[8] = score
        return point

    monkeypatch.setattr(PeriodicEvaluator, "evaluate", evaluate)
    return calls


@pytest.fixture
def scored(monkeypatch: pytest.MonkeyPatch) -> list[tuple[dict[str, th.Tensor], float]]:
    return _score_evaluations(monkeypatch)


def _train(folder: Path, *overrides: str) -> Path:
    folder.mkdir()
    with working_directory(folder):
        (outcome,) = train_from_args([*RUN, *overrides])
    return Path(outcome.output_dir)


class EvaluatedRun(NamedTuple):
    """The run with evaluation on, its evaluations' weights and stand-in scores, its rollout boundaries."""

    path: Path
    scored: list[tuple[dict[str, th.Tensor], float]]
    boundaries: list[int]


@pytest.fixture(scope="module")
def evaluated_run(tmp_path_factory: pytest.TempPathFactory) -> EvaluatedRun:
    """:data:`RUN` with :data:`EVAL`, scored by :func:`_score`: trained once for the points test and as the
    uninterrupted reference of the resume test."""
    with pytest.MonkeyPatch.context() as patch:
        scored = _score_evaluations(patch)
        boundaries = _record_boundaries(patch)
        path = _train(tmp_path_factory.mktemp("evaluated") / "on", *EVAL)
    return EvaluatedRun(path, scored, boundaries)


def _messages(run_dir: Path, topic: str) -> list[list[dict[str, Any]]]:
    """Per attempt (train.mcap, train-2.mcap, ...), the flat messages of ``topic``."""
    logs = sorted((run_dir / "logs").glob("train*.mcap"), key=lambda p: int(p.stem.partition("-")[2] or 1))
    return [[flatten_metrics(m.data) for m in McapLogReader(p).read(topic)] for p in logs]


def _weights(path: Path) -> dict[str, th.Tensor]:
    _, params, _ = load_from_zip_file(path, device="cpu", print_system_info=False)
    return params["policy"]


def _same(a: dict[str, th.Tensor], b: dict[str, th.Tensor]) -> bool:
    return a.keys() == b.keys() and all(th.equal(a[k], b[k]) for k in a)


def test_eval_points_best_zip_and_untouched_training(evaluated_run: EvaluatedRun, short_run: Path) -> None:
    run_dir, scored, boundaries = evaluated_run
    (points,) = _messages(run_dir, TRAIN_EVAL)
    assert len(points) >= 4
    # The last point is the run's end, at the final weights.
    assert points[-1]["final"] and not any(p["final"] for p in points[:-1])
    assert points[-1]["agent_steps"] == read_state(run_dir / "checkpoints" / "final.zip")["agent_steps"]
    assert _same(scored[-1][0], _weights(run_dir / "checkpoints" / "final.zip"))
    # At the first rollout boundary past every multiple of `every`: each point's agent-steps are a
    # boundary's, past its multiple, and the boundary before it was not; no multiple is skipped.
    for k, point in enumerate(points[:-1], start=1):
        steps = int(point["agent_steps"])
        assert steps in boundaries and steps >= k * EVERY
        assert boundaries[boundaries.index(steps) - 1] < k * EVERY
        assert point["evaluation"] == k
    assert max(boundaries) < len(points) * EVERY
    # The same scenarios each time: dev ids 0..1 of eval seed 1000, both drone counts, the run's shield.
    for point in points:
        assert (point["split"], point["seed"], point["first_scenario"], point["last_scenario"]) == (
            "dev",
            1000,
            0,
            1,
        )
        assert point["shield"] == "drones" and point["drone_counts"] == [4, 8]
        assert sum(v for k, v in point.items() if k.startswith("drones_4/endings/")) == 2
        assert 0.0 <= point["drones_4/effectiveness"] <= 100.0
    assert [p["wall_s"] for p in points] == sorted(p["wall_s"] for p in points)
    # best.zip: the first point with the highest score, its weights exactly.
    scores = [p["effectiveness"] for p in points]
    assert scores == [score for _, score in scored] and len(set(scores)) > 1
    assert all(p["score_name"] == "effectiveness" and p["score"] == p["effectiveness"] for p in points)
    assert not any("goal_fraction" in k for p in points for k in p)  # no paddock, no share in it
    best = int(np.argmax(scores))
    assert best > 0  # (the stand-in scores make this test pick a later point, not just the first)
    best_zip = run_dir / "checkpoints" / "best.zip"
    assert _same(_weights(best_zip), scored[best][0])
    assert read_state(best_zip)["agent_steps"] == points[best]["agent_steps"]
    record = RunFolder.open(run_dir).manifest.extra["eval_best"]
    assert record["agent_steps"] == points[best]["agent_steps"]
    assert record["effectiveness"] == record["score"] == scores[best] and record["drone_count"] == 8
    assert record["score_name"] == "effectiveness"
    assert [p["best_score"] for p in points] == list(np.maximum.accumulate(scores))
    # Evaluating changed nothing in training: the same final weights as the run without it (the session's
    # short run: this run with train.eval.every=0), whose checkpoints and log carry no trace of it.
    assert SHORT_TRAIN == (*RUN, "train.eval.every=0")
    off_dir = short_run
    final = "checkpoints/final.zip"
    assert _same(_weights(run_dir / final), _weights(off_dir / final))
    assert not (off_dir / "checkpoints" / "best.zip").exists()
    assert "next_eval" not in read_state(off_dir / final)["counters"]
    assert _messages(off_dir, TRAIN_EVAL) == [[]]
    assert "eval_best" not in RunFolder.open(off_dir).manifest.extra


def test_resume_across_an_eval_point_gives_the_uninterrupted_points(
    tmp_path: Path, scored, evaluated_run: EvaluatedRun
) -> None:
    reference = evaluated_run.path
    (expected,) = _messages(reference, TRAIN_EVAL)
    # Stop late in the run, then resume from the periodic checkpoint before the last evaluations (as after a
    # kill -9: interrupted.zip removed), so the resumed attempt evaluates again at points the first made.
    run_dir = interrupt_and_resume([*RUN, *EVAL], tmp_path)
    attempts = _messages(run_dir, TRAIN_EVAL)
    first = attempts[0]  # the first attempt's log, as it stopped
    assert len(attempts) == 2 and first and attempts[1]
    start = int(attempts[1][0]["agent_steps"])
    redone = [p for p in first if int(p["agent_steps"]) >= start]
    assert redone, "the resume should start before an evaluation the first attempt made"
    merged = [p for p in first if int(p["agent_steps"]) < start] + attempts[1]

    def key(p: dict[str, Any]) -> tuple:
        return tuple(
            p[k]
            for k in sorted(p)
            if k not in ("wall_s", "eval_s", "evals_wall_s") and not k.startswith("level")
        )

    assert [key(p) for p in merged] == [key(p) for p in expected]
    assert [key(p) for p in redone] == [key(p) for p in attempts[1][: len(redone)]]
    for name in ("best.zip", "final.zip"):
        assert _same(_weights(run_dir / "checkpoints" / name), _weights(reference / "checkpoints" / name))


def test_the_evaluator_plays_herdctl_evals_protocol_and_leaves_the_random_streams(tmp_path, monkeypatch):
    run_dir = _train(tmp_path / "run", "train.eval.every=0", "curriculum.start_level=6")
    plan = plan_training(compose([*RUN, *EVAL]))
    evaluator = PeriodicEvaluator(plan.env, plan.train.eval)
    checkpoint = run_dir / "checkpoints" / "final.zip"
    policy = PPO.load(checkpoint, device="cpu").policy
    th.manual_seed(5)
    np.random.seed(5)  # noqa: NPY002
    random.seed(5)
    before = (th.rand(3), np.random.rand(3), random.random())  # noqa: NPY002
    th.manual_seed(5)
    np.random.seed(5)  # noqa: NPY002
    random.seed(5)
    a = evaluator.evaluate(policy)
    after = (th.rand(3), np.random.rand(3), random.random())  # noqa: NPY002
    assert th.equal(before[0], after[0]) and np.array_equal(before[1], after[1]) and before[2] == after[2]
    b = evaluator.evaluate(policy)
    assert (a.effectiveness, a.centroid_distance, a.endings) == (
        b.effectiveness,
        b.centroid_distance,
        b.endings,
    )
    # The same figures as the protocol herdctl eval runs, from the checkpoint, on dev ids 0..1 of seed 1000.
    rows = []
    for batch in run_protocol(
        lambda core: LearnedController.from_checkpoint(checkpoint, core),
        evaluator.env,
        (4, 8),
        2,
        1000,
        split="dev",
    ):
        assert batch.scenario_ids.tolist() == [0, 1]
        rows += episode_rows(batch, "rl", 0.1, 0.5)
    for count in (4, 8):
        finals = [r["centroid_distance_final"] for r in rows if r["drone_count"] == count]
        assert a.centroid_distance[count] == pytest.approx(float(np.mean(finals)), rel=1e-12)


@pytest.mark.parametrize(
    ("override", "message"),
    [
        ("train.eval.every=-5", r"train.eval.every=-5 is out of range: allowed an integer >= 0"),
        ("train.eval.episodes=0", r"train.eval.episodes=0 is out of range: allowed an integer in \[1, "),
        ("train.eval.episodes=1000001", r"train.eval.episodes=1000001 is out of range: .*dev split"),
        (
            "train.eval.drone_counts=[]",
            r"train.eval.drone_counts=\[\] is out of range: allowed null or a non",
        ),
        (
            "train.eval.drone_counts=[8,8]",
            r"train.eval.drone_counts=\[8, 8\] is out of range: allowed distinct",
        ),
        (
            "train.eval.best_at=6",
            r"train.eval.best_at=6 is out of range: allowed one of train.eval.drone_counts",
        ),
        ("train.eval.episode_seconds=0", r"train.eval.episode_seconds=0.0 is out of range: allowed > 0 s"),
        ("train.eval.seed=-1", r"train.eval.seed=-1 is out of range"),
        ("train.eval.every=abc", r"train.eval.every='abc' has the wrong type: expected an integer"),
    ],
)
def test_bad_eval_values_are_refused_in_one_line(tmp_path: Path, monkeypatch, override, message) -> None:
    monkeypatch.chdir(tmp_path)
    with pytest.raises(ConfigError, match=message) as info:
        train_from_args([*TINY_TRAIN, override])
    assert "\n" not in str(info.value)
    assert not (tmp_path / "runs").exists()


def test_eval_drone_counts_must_fit_the_runs_slots() -> None:
    with pytest.raises(ConfigError, match=r"train.eval.drone_counts=\[10\] .* <= drones.max \(8\)"):
        plan_training(compose([*TINY_TRAIN, "drones.max=8", "train.eval.drone_counts=[10]"]))
    off = plan_training(
        compose([*TINY_TRAIN, "drones.max=8", "train.eval.every=0", "train.eval.drone_counts=[10]"])
    )
    assert off.train.eval.drone_counts == (10,)  # off: not checked against the run
    # The defaults: 8 drones, or the run's slots if fewer; best.zip judged at that count.
    default = plan_training(compose(list(TINY_TRAIN))).train.eval
    assert (default.drone_counts, default.best_at) == ((8,), 8)
    small = plan_training(compose([*TINY_TRAIN, "drones.min=4", "drones.max=6"])).train.eval
    assert (small.drone_counts, small.best_at) == ((6,), 6)
    several = plan_training(compose([*TINY_TRAIN, "train.eval.drone_counts=[4,12]"])).train.eval
    assert several.best_at == 4


# A drive run's evaluation: 2 dev episodes of 2 s at 8 drones, the paddock so near that part of the herd
# starts in it (else every share would be 0 and a wrong one could not show).
DRIVE = ("task=drive", "reward=drive", "env.goal.distance=2.0", "env.goal.radius=3.0")


def test_a_drive_runs_score_is_the_share_of_the_herd_in_the_paddock(tiny_run) -> None:
    # obs.goal=false: the encirclement checkpoint flies as it is (no paddock inputs to widen to)
    plan = plan_training(
        compose([*TINY_TRAIN, *DRIVE, *EVAL, "train.eval.drone_counts=[8]", "obs.goal=false"])
    )
    evaluator = PeriodicEvaluator(plan.env, plan.train.eval)
    assert evaluator.score_name == "goal_fraction"
    assert PeriodicEvaluator(
        plan_training(compose([*TINY_TRAIN, *EVAL])).env, plan.train.eval
    ).score_name == ("effectiveness")
    checkpoint = Path(tiny_run.output_dir) / "checkpoints" / "final.zip"
    point = evaluator.evaluate(PPO.load(checkpoint, device="cpu").policy)
    rows = []
    for batch in run_protocol(
        lambda core: LearnedController.from_checkpoint(checkpoint, core),
        evaluator.env,
        (8,),
        2,
        1000,
        split="dev",
    ):
        rows += episode_rows(batch, "rl", 0.1, 0.5)
    shares = [r["goal_fraction_final"] for r in rows]
    assert len(shares) == 2 and 0.0 < np.mean(shares) <= 1.0
    assert point.goal_fraction[8] == pytest.approx(100.0 * float(np.mean(shares)), rel=1e-12)
    assert point.score("goal_fraction") is point.goal_fraction
    assert point.score("effectiveness") is point.effectiveness
    with pytest.raises(KeyError, match="unknown score 'reward': allowed"):
        point.score("reward")
    message = evaluator.message(point, agent_steps=0)
    assert message["score_name"] == "goal_fraction"
    assert message["score"] == message["drones_8/goal_fraction"] == point.goal_fraction[8]
    assert message["effectiveness"] == message["drones_8/effectiveness"] == point.effectiveness[8]


def test_a_drive_runs_best_zip_keeps_the_best_share_in_the_paddock(tmp_path, monkeypatch, tiny_run) -> None:
    """best.zip follows the share in the paddock, not the effectiveness, which is made to disagree."""
    calls: list[tuple[dict[str, th.Tensor], float]] = []
    real = PeriodicEvaluator.evaluate

    def evaluate(self: PeriodicEvaluator, policy: Any):
        point = real(self, policy)
        first = next(iter(policy.parameters()))  # a stand-in share, a function of the weights alone
        share = float(abs(first.detach().double().sum().item()) * 1e4 % 100.0)
        calls.append(({k: v.detach().clone() for k, v in policy.state_dict().items()}, share))
        point.goal_fraction[8] = share
        point.effectiveness[8] = 100.0 - share  # the best effectiveness is the worst share
        return point

    monkeypatch.setattr(PeriodicEvaluator, "evaluate", evaluate)
    start = Path(tiny_run.output_dir) / "checkpoints" / "final.zip"
    run_dir = _train(
        tmp_path / "drive",
        *DRIVE,
        "curriculum=drive",
        f"init_from={start}",
        *EVAL,
        "train.eval.drone_counts=[8]",
    )
    (points,) = _messages(run_dir, TRAIN_EVAL)
    shares = [p["drones_8/goal_fraction"] for p in points]
    assert shares == [share for _, share in calls] and len(set(shares)) > 1
    assert [p["score"] for p in points] == shares and {p["score_name"] for p in points} == {"goal_fraction"}
    assert [p["best_score"] for p in points] == list(np.maximum.accumulate(shares))
    best = int(np.argmax(shares))
    assert best != int(np.argmax([p["effectiveness"] for p in points]))
    assert _same(_weights(run_dir / "checkpoints" / "best.zip"), calls[best][0])
    record = RunFolder.open(run_dir).manifest.extra["eval_best"]
    assert (record["score_name"], record["score"]) == ("goal_fraction", shares[best])
    assert record["effectiveness"] == points[best]["effectiveness"]
    assert record["episode_seconds"] == 2.0
    # Left to itself, task=drive evaluates during training on the drive's own 180-s episodes.
    assert plan_training(compose([*TINY_TRAIN, *DRIVE])).train.eval.episode_seconds == 180.0
