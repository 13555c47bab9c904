"""A benchmark's plan: every training job (setup x seed) and evaluation job (controller x condition), and
the folders they go to under ``runs/benchmarks/<name>/`` (:mod:`herdctl.benchmark.runner` runs them,
:mod:`herdctl.benchmark.results` reads their folders back).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

from herdctl.benchmark.config import BenchmarkConfig, condition_key
from herdctl.errors import ConfigError, HerdctlError

DEFAULT_ROOT = Path("runs") / "benchmarks"


@dataclass(frozen=True)
class TrainJob:
    """One setup trained with one seed."""

    setup: str
    seed: int
    folder: Path


@dataclass(frozen=True)
class EvalJob:
    """One controller evaluated under one condition (a trained policy: of one seed)."""

    controller: str
    seed: int | None  # the training seed of a learned setup; None for a baseline
    condition: dict[str, str]
    folder: Path
    args: tuple[str, ...]


@dataclass
class BenchmarkPlan:
    """Every job of a benchmark, and where it goes."""

    config: BenchmarkConfig
    root: Path
    budget_scales: dict[str, float]
    train: list[TrainJob] = field(default_factory=list)
    evals: list[EvalJob] = field(default_factory=list)

    def train_folder(self, setup: str) -> Path:
        return self.root / "train" / setup


def _curriculum_budget(overrides: Sequence[str]) -> float:
    """The sum of the level budgets (agent-steps, ``budget_scale`` applied) a training config composes to."""
    from herdctl.config.hydra import compose
    from herdctl.train.plan import plan_training

    plan = plan_training(compose(list(overrides)))
    return float(sum(level.promotion.max_timesteps for level in plan.curriculum.levels))


def budget_scale(setup_overrides: Sequence[str], config: BenchmarkConfig) -> float:
    """``curriculum.budget_scale`` giving a setup the benchmark's ``agent_steps`` in all (1.0 if unset)."""
    overrides = [*setup_overrides, *config.train_overrides]
    if config.agent_steps is None:
        return 1.0
    if any(o.lstrip("+").startswith("curriculum.budget_scale=") for o in overrides):
        raise ConfigError(
            "agent_steps sets every setup's curriculum.budget_scale: drop curriculum.budget_scale from "
            "setups and train_overrides, or set agent_steps: null"
        )
    return config.agent_steps / _curriculum_budget([*overrides, "curriculum.budget_scale=1.0"])


def validate_evaluations(config: BenchmarkConfig) -> None:
    """Compose every condition's evaluation before anything trains, so a bad key fails in seconds, not
    after hours of training (a learned setup's is checked with a baseline standing in for its policy)."""
    from herdctl.evaluate.plan import plan_evaluation

    for condition in config.condition_names():
        common = [*config.condition_overrides(condition), *config.eval_overrides]
        try:
            if config.setups:
                plan_evaluation([*common, "controller=random"])
            for overrides in config.baselines.values():
                plan_evaluation([*overrides, *common])
        except HerdctlError as exc:
            raise ConfigError(
                f"benchmark {config.name!r}, condition {condition_key(condition)}: {exc}"
            ) from exc


def plan_benchmark(config: BenchmarkConfig, root: Path | None = None) -> BenchmarkPlan:
    """Every job of ``config``; composes each setup's training config and each condition's evaluation once
    (a bad key fails here, before anything runs)."""
    root = (DEFAULT_ROOT if root is None else Path(root)) / config.name
    scales = {name: budget_scale(overrides, config) for name, overrides in config.setups.items()}
    validate_evaluations(config)
    plan = BenchmarkPlan(config, root, scales)
    for setup in config.setups:
        for seed in config.seeds:
            plan.train.append(TrainJob(setup, seed, plan.train_folder(setup) / f"seed-{seed}"))
    conditions = config.condition_names()
    for job in plan.train:
        for condition in conditions:
            folder = root / "eval" / job.setup / f"seed-{job.seed}" / condition_key(condition)
            args = (
                f"run={job.folder}",
                *config.condition_overrides(condition),
                *config.eval_overrides,
                f"out={folder}",
            )
            plan.evals.append(EvalJob(job.setup, job.seed, condition, folder, args))
    for baseline, overrides in config.baselines.items():
        for condition in conditions:
            folder = root / "eval" / baseline / condition_key(condition)
            args = (
                *overrides,
                *config.condition_overrides(condition),
                *config.eval_overrides,
                f"out={folder}",
            )
            plan.evals.append(EvalJob(baseline, None, condition, folder, args))
    return plan
