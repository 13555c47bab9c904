"""Running a benchmark: the training sweeps through Hydra's launcher, then every evaluation, then the results.

Layout under ``runs/benchmarks/<name>/`` (git-ignored, like every run folder)::

    train/<setup>/seed-<s>/                 one training run folder per setup and seed (a Hydra sweep per
                                            setup, so the launcher in launcher_overrides runs the seeds)
    eval/<controller>/seed-<s>/<condition>/ the evaluation of a trained policy under one condition
    eval/<baseline>/<condition>/            a baseline's evaluation (no training seed)

Every step is skipped when its folder already holds a completed result, and an interrupted or killed
training run is resumed, so running the benchmark again after an interruption finishes it instead of
starting over. The results (``results/<name>/``, tracked by git) are written from these folders alone by
:func:`herdctl.benchmark.results.write_results`.
"""

from __future__ import annotations

import logging
import os
import shutil
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from herdctl.benchmark.config import BenchmarkConfig, condition_key
from herdctl.benchmark.plan import BenchmarkPlan, EvalJob, plan_benchmark
from herdctl.benchmark.results import DEFAULT_RESULTS, write_results
from herdctl.errors import HerdctlError
from herdctl.tracking.errors import RunFolderError
from herdctl.tracking.formats import EPISODES_CSV, MANIFEST
from herdctl.tracking.manifest import RunStatus
from herdctl.tracking.run_folder import RunFolder

log = logging.getLogger("herdctl.benchmark")


def _status(folder: Path) -> str | None:
    """A run folder's effective status (``dead`` for a killed one), or None when there is none."""
    if not (folder / MANIFEST).is_file():
        return None
    try:
        return RunFolder.open(folder).effective_status
    except RunFolderError:
        return "damaged"


def eval_done(job: EvalJob) -> bool:
    """Whether an evaluation's folder holds its completed result."""
    return _status(job.folder) == RunStatus.COMPLETED and (job.folder / EPISODES_CSV).is_file()


def _train_setup(plan: BenchmarkPlan, setup: str, seeds: list[int], say: Callable[[str], None]) -> None:
    """Train ``seeds`` of one setup as one Hydra sweep (the benchmark's launcher runs the jobs)."""
    from herdctl.train.launch import train_from_args

    config = plan.config
    args = [
        "-m",
        f"seed={','.join(str(s) for s in seeds)}",
        *config.setups[setup],
        *config.train_overrides,
        f"curriculum.budget_scale={plan.budget_scales[setup]!r}",
        f"name={setup}",
        f"hydra.sweep.dir={plan.train_folder(setup)}",
        "hydra.sweep.subdir=seed-${seed}",
        *config.launcher_overrides,
    ]
    say(f"training {setup}: seeds {', '.join(map(str, seeds))} (herdctl train {' '.join(args)})")
    train_from_args(args)


def run_training(plan: BenchmarkPlan, say: Callable[[str], None] = log.info) -> None:
    """Train every (setup, seed) not yet completed: resume the interrupted or killed ones, sweep the rest."""
    from herdctl.train.launch import train_from_args

    for setup in plan.config.setups:
        todo: list[int] = []
        for job in (j for j in plan.train if j.setup == setup):
            status = _status(job.folder)
            if status == RunStatus.COMPLETED:
                say(f"training {setup} seed {job.seed}: done ({job.folder})")
            elif status in (RunStatus.INTERRUPTED, RunStatus.FAILED, "dead"):
                say(f"training {setup} seed {job.seed}: resuming the {status} run {job.folder}")
                train_from_args([f"resume={job.folder}"])
            elif status is None:
                if job.folder.exists():  # a folder without a manifest: Hydra's leftovers of a failed start
                    shutil.rmtree(job.folder)
                todo.append(job.seed)
            else:
                raise HerdctlError(
                    f"training run {job.folder} is {status}: wait for it, or remove the folder to retrain"
                )
        if todo:
            _train_setup(plan, setup, todo, say)


def _evaluate(args: Sequence[str]) -> str:
    """One evaluation, in a worker process: its own console output stays quiet."""
    import contextlib
    import io

    from rich.console import Console

    from herdctl.evaluate.command import evaluate

    with contextlib.redirect_stdout(io.StringIO()):  # evaluate prints its summary table
        return str(evaluate(list(args), force=True, console=Console(file=io.StringIO())))


def run_evaluations(
    plan: BenchmarkPlan, say: Callable[[str], None] = log.info, runner: Callable[..., Any] | None = None
) -> None:
    """Every evaluation not yet completed, ``eval_jobs`` at a time (one process each)."""
    todo = [job for job in plan.evals if not eval_done(job)]
    done = len(plan.evals) - len(todo)
    if done:
        say(f"evaluations: {done} of {len(plan.evals)} already done")
    if not todo:
        return
    missing = [job for job in todo if job.seed is not None and _status(_trained(job)) != RunStatus.COMPLETED]
    if missing:
        raise HerdctlError(f"{_trained(missing[0])} is not a completed training run: train it first")
    jobs = plan.config.eval_jobs
    say(f"evaluations: {len(todo)} to run, {jobs} at a time")
    if runner is None and jobs > 1:
        from joblib import Parallel, delayed

        # One torch thread per evaluation (evaluate sets it), one process per job: the jobs share the cores.
        parallel = Parallel(n_jobs=jobs, backend="loky", return_as="generator_unordered")
        for folder in parallel(delayed(_evaluate)(job.args) for job in todo):
            say(f"evaluation written to {folder}")
        return
    run = runner or _evaluate
    for job in todo:
        say(
            f"evaluating {job.controller}{'' if job.seed is None else f' seed {job.seed}'} "
            f"under {condition_key(job.condition)}"
        )
        say(f"evaluation written to {run(job.args)}")


def _trained(job: EvalJob) -> Path:
    return Path(next(a for a in job.args if a.startswith("run=")).split("=", 1)[1])


def run_benchmark(
    config: BenchmarkConfig,
    root: Path | None = None,
    results: Path | None = None,
    argv: Sequence[str] | None = None,
    say: Callable[[str], None] = log.info,
) -> Path:
    """Train, evaluate and write the results of ``config``; returns the results folder."""
    plan = plan_benchmark(config, root)
    os.makedirs(plan.root, exist_ok=True)
    run_training(plan, say)
    run_evaluations(plan, say)
    out = write_results(plan, (DEFAULT_RESULTS if results is None else Path(results)) / config.name, argv)
    say(f"results written to {out}")
    return out
