"""From ``herdctl train`` arguments to training runs: new runs and sweeps through Hydra, resumes directly.

``resume=<run folder>`` continues that run in its own folder (no new Hydra folder); anything else is
composed by Hydra, one run folder per job. A sweep writes ``sweep.json`` beside its jobs: each job's
overrides, folder, status and error, so a failed job never hides the others.
"""

from __future__ import annotations

import json
import logging
from collections.abc import Sequence
from pathlib import Path

from omegaconf import DictConfig

from herdctl.config.hydra import JobOutcome, run_hydra, split_args
from herdctl.errors import HerdctlError
from herdctl.tracking.atomic import write_atomic
from herdctl.tracking.formats import SWEEP_JOBS, SWEEP_JSON
from herdctl.train.trainer import TrainResult, resume, train, validate_training

log = logging.getLogger("herdctl.train")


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
