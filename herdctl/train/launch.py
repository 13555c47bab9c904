"""From ``herdctl train`` arguments to training runs: new runs and sweeps through Hydra, resumes directly.

:func:`train` starts a new run in its folder, :func:`resume` continues one from its newest checkpoint; both
check everything that can fail first, then make (or reopen) the run folder and its MCAP log with stop
signals held and hand them to :class:`herdctl.train.trainer.Trainer`.

``resume=<run folder>`` continues that run in its own folder (no new Hydra folder); anything else is
composed by Hydra, one run folder per job. A sweep writes ``sweep.json`` beside its jobs: each job's
overrides, folder, status and error, so a failed job never hides the others.
"""

from __future__ import annotations

import contextlib
import json
import logging
import sys
from collections.abc import Sequence
from pathlib import Path

from omegaconf import DictConfig

from herdctl.config.hydra import JobOutcome, run_hydra, split_args
from herdctl.errors import HerdctlError
from herdctl.memory import require_memory
from herdctl.tracking import RunFolder
from herdctl.tracking.atomic import write_atomic
from herdctl.tracking.checkpoint import checkpoints_by_recency, next_level, read_state, remove_partial_writes
from herdctl.tracking.formats import SWEEP_JOBS, SWEEP_JSON
from herdctl.tracking.signals import deferred_stops, stop_signals
from herdctl.train.checks import check_checkpoint, validate_training
from herdctl.train.plan import SIZE_KEYS, plan_training, training_memory, training_memory_line
from herdctl.train.trainer import Trainer, TrainResult, open_train_log

log = logging.getLogger("herdctl.train")


def train(cfg: DictConfig, run_dir: Path, argv: Sequence[str] | None = None) -> TrainResult:
    """Train in ``run_dir`` (Hydra's job folder): a new run from the composed config.

    The run folder, its ``with`` block and the MCAP log (its header and a first message on disk at once)
    are made together with stop signals held, so a Ctrl-C or SIGTERM at any moment leaves the run marked
    interrupted and its log readable.
    """
    plan = validate_training(cfg)
    overrides = _hydra_overrides()
    init_from = plan.config.get("init_from")
    with stop_signals(), contextlib.ExitStack() as stack:
        with deferred_stops():
            run = RunFolder.create_at(
                run_dir,
                plan.name,
                plan.config,
                seed=plan.seed,
                argv=list(argv) if argv is not None else sys.argv,
                overrides=overrides,
            )
            stack.enter_context(run)
            mcap = stack.enter_context(open_train_log(run))
        log.info("run %s: %s", run.path, training_memory_line(plan))
        trainer = Trainer(plan, run, init_from=Path(init_from) if init_from else None, mcap=mcap)
        return trainer.run()


def resume(run_dir: str | Path, force: bool = False) -> TrainResult:
    """Continue a run that was interrupted, failed or killed, from its newest readable checkpoint, exactly
    as it would have gone on (see :class:`Trainer`). Everything that can fail is checked before the run is
    touched; the resumed run logs to the console and appends to its ``herdctl.log`` as a new one does."""
    from herdctl.config.hydra import job_logging

    folder = RunFolder.open(run_dir)
    folder.check_resumable(force=force)
    plan = plan_training(folder.load_config())
    require_memory(training_memory(plan), "this training run", plan.config, SIZE_KEYS)
    skipped: list[str] = []
    checkpoint = None
    for path, state in checkpoints_by_recency(folder.checkpoints_dir):
        if isinstance(state, dict):
            checkpoint = path
            break
        skipped.append(str(state))
    if checkpoint is not None:
        check_checkpoint(checkpoint, plan)
    with stop_signals(), job_logging(folder.path), contextlib.ExitStack() as stack:
        for problem in skipped:
            log.warning("skipping an unreadable checkpoint: %s", problem)
        with deferred_stops():
            run = RunFolder.resume(run_dir, force=force)
            stack.enter_context(run)
            remove_partial_writes(run.checkpoints_dir)
            mcap = stack.enter_context(open_train_log(run, checkpoint))
        if checkpoint is None:
            log.info(
                "resuming %s (attempt %d): no checkpoint, training from the start",
                run.path,
                run.manifest.attempts,
            )
        else:
            state = read_state(checkpoint)
            k = next_level(state, checkpoint)
            where = (
                f"level {k + 1}/{len(plan.curriculum.levels)} {plan.curriculum.levels[k].name}"
                if k < len(plan.curriculum.levels)
                else "every level done"
            )
            log.info(
                "resuming %s (attempt %d) from %s: %s, %s agent-steps",
                run.path,
                run.manifest.attempts,
                checkpoint.name,
                where,
                f"{int(state.get('agent_steps', 0)):,}",
            )
        log.info("run %s: %s", run.path, training_memory_line(plan))
        return Trainer(plan, run, resume_from=checkpoint, mcap=mcap).run()


def _hydra_overrides() -> list[str]:
    from hydra.core.hydra_config import HydraConfig

    try:
        return list(HydraConfig.get().overrides.task)
    except ValueError:  # not under Hydra (tests, plain Python)
        return []


def _task(cfg: DictConfig, run_dir: Path) -> dict:
    result = train(cfg, run_dir)
    return _summary(result)


def _summary(result: TrainResult) -> dict:
    return {
        "run_dir": str(result.run_dir),
        "level": result.level + 1,
        "agent_steps": result.agent_steps,
        "wall_s": round(result.wall_s, 3),
        "agent_steps_per_s": round(result.agent_steps_per_s, 1),
        "checkpoint": None if result.checkpoint is None else str(result.checkpoint),
    }


def _validate(cfg: DictConfig) -> None:
    validate_training(cfg)  # the config, an init_from checkpoint and the memory, before any folder


def train_from_args(args: Sequence[str]) -> list[JobOutcome]:
    """Run ``herdctl train ARGS``; raises :class:`HerdctlError` if the run (or any sweep job) failed."""
    resumes = [a for a in args if a.startswith("resume=")]
    if resumes:
        if len(args) != 1:
            raise HerdctlError(
                "resume=<run folder> takes no other arguments: the run continues with its own config"
            )
        path = resumes[0].split("=", 1)[1]
        result = resume(path)
        return [JobOutcome([resumes[0]], str(result.run_dir), True, value=_summary(result))]
    if split_args(args).multirun:
        # Jobs run side by side, one per core: with several torch threads each, OpenMP barriers stall when
        # the other cores are taken (a 2-job sweep here trained 8x slower with 2 threads a job than with 1);
        # and a job's environment worker would take a core from the next job.
        # Jobs side by side cannot share one live display: each logs plain progress lines instead.
        for key, value in (("algo.torch_threads", 1), ("algo.env_processes", 1), ("train.display", "plain")):
            if not any(a.lstrip("+").startswith(f"{key}=") for a in args):
                args = [*args, f"{key}={value}"]
    outcomes = run_hydra(_task, args, _validate)
    if split_args(args).multirun and outcomes:
        write_sweep_index(outcomes)
    failed = [o for o in outcomes if not o.ok]
    if failed:
        if len(outcomes) == 1:
            raise HerdctlError(failed[0].error or "training failed")
        names = "; ".join(f"{' '.join(o.overrides)}: {o.error}" for o in failed)
        raise HerdctlError(f"{len(failed)} of {len(outcomes)} sweep jobs failed: {names}")
    return outcomes


def write_sweep_index(outcomes: list[JobOutcome]) -> Path:
    """``sweep.json`` in the sweep folder (the parent of the jobs' folders)."""
    folder = Path(outcomes[0].output_dir).parent
    folder.mkdir(parents=True, exist_ok=True)
    index = {
        SWEEP_JOBS: [
            {
                "overrides": o.overrides,
                "run_dir": o.output_dir,
                "status": "completed" if o.ok else "failed",
                "error": o.error,
                "result": o.value,
            }
            for o in outcomes
        ]
    }
    path = folder / SWEEP_JSON
    return write_atomic(path, json.dumps(index, indent=2))
