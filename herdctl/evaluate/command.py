"""``herdctl eval``: the protocol for one controller, written to an evaluation folder.

An evaluation folder holds ``manifest.json`` (kind ``eval``), ``.hydra/config.yaml`` (the config used),
``episodes.csv`` (one row per episode, :data:`herdctl.tracking.formats.EPISODE_COLUMNS` then
:data:`~herdctl.tracking.formats.SHIELD_COLUMNS`), ``summary.json`` (the split, seed, cattle preset
and the shield that was on; per drone count: effectiveness mean, median, quartiles; collisions, unsafe
episodes, closest approaches; the shield's interventions; timing) and ``logs/eval.mcap``:
``/eval/episodes`` carries one message per episode with its series at ``eval.series_hz`` and the
shield's per-episode figures, and
``/eval/scenes/<controller>/<drones>/<episode>`` the first ``eval.trajectory_episodes`` episodes of each
drone count as Foxglove scenes. The manifest's ``extra.shield`` names the shield too, so results with and
without one are never mixed up.

A learned policy's evaluation goes into its run folder, ``<run>/evals/<time>-<controller>/``; a baseline's
into a run folder of its own, ``runs/<date>/<time>-eval-<controller>/``. Every evaluation gets a new
folder, so nothing already written is overwritten; ``out=<dir>`` names one, and only ``--force`` lets it
replace an existing one.
"""

from __future__ import annotations

import contextlib
import csv
import json
import shutil
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from rich.console import Console

from herdctl.config.mapping import to_dict
from herdctl.control import (
    CBFConfig,
    CBFController,
    RandomController,
    RushConfig,
    RushController,
    StrombomConfig,
    StrombomController,
)
from herdctl.env import HerdingEnvCore
from herdctl.errors import HerdctlError
from herdctl.evaluate.display import EvalProgress, print_summary
from herdctl.evaluate.log import EPISODE_SCHEMA, LiveStream, live_channels, log_batch
from herdctl.evaluate.plan import (
    EvalPlan,
    evaluation_memory,
    herd_sizes,
    plan_evaluation,
    split_eval_args,
    with_herd_size,
)
from herdctl.memory import require_memory
from herdctl.progress import table_console
from herdctl.protocol.episodes import episode_rows, summarise
from herdctl.protocol.play import ControllerFactory, run_protocol
from herdctl.tracking import McapLogWriter, RunFolder, formats
from herdctl.tracking.atomic import atomic_file, write_atomic
from herdctl.tracking.formats import EPISODE_COLUMNS, HERD_COLUMNS, SHIELD_COLUMNS
from herdctl.tracking.live import LiveView
from herdctl.tracking.signals import deferred_stops, stop_signals


def _factory(plan: EvalPlan) -> ControllerFactory:
    if plan.controller == "cbf":
        cbf = CBFConfig.from_mapping(plan.config.get("controller", {}))
        return lambda core: CBFController(cbf)
    if plan.controller == "random":
        hold = float(plan.config.get("controller", {}).get("hold", 1.0))
        return lambda core: RandomController(seed=plan.eval.seed, hold=hold)
    if plan.controller == "rush":
        rush = RushConfig.from_mapping(plan.config.get("controller", {}))
        return lambda core: RushController(rush)
    if plan.controller == "strombom":
        strombom = StrombomConfig.from_mapping(plan.config.get("controller", {}))
        return lambda core: StrombomController(strombom)
    from herdctl.control.learned import LearnedController

    assert plan.checkpoint is not None
    return lambda core: LearnedController.from_checkpoint(plan.checkpoint, core)


def _output_folder(plan: EvalPlan, force: bool, argv: Sequence[str], overrides: Sequence[str]) -> RunFolder:
    name = f"eval-{plan.controller}"
    extra = {
        "controller": plan.controller,
        "checkpoint": None if plan.checkpoint is None else str(plan.checkpoint),
        "drone_counts": list(plan.eval.drone_counts),
        "episodes": plan.eval.episodes,
        "seed": plan.eval.seed,
        "split": plan.eval.split,
        "cattle": plan.env.world.env.cattle.name,
        "evaluates": None if plan.run_dir is None else str(plan.run_dir),
        "shield": plan.env.world.shield.label,
        "task": plan.env.world.env.goal.task,
    }
    common = dict(seed=plan.eval.seed, argv=list(argv), overrides=list(overrides), kind="eval", extra=extra)
    if plan.out is not None:
        target = Path(plan.out)
        if target.exists() and any(target.iterdir()):
            if not force:
                raise HerdctlError(f"{target} exists and is not empty: pass --force to replace it")
            shutil.rmtree(target)
        return RunFolder.create_at(target, name, plan.config, **common)
    root = plan.run_dir / "evals" if plan.run_dir is not None else Path("runs")
    return RunFolder.create(
        root, plan.controller if plan.run_dir is not None else name, plan.config, **common
    )


def evaluate(args: Sequence[str], force: bool = False, console: Console | None = None) -> Path:
    """Run ``herdctl eval ARGS``; returns the evaluation folder."""
    import torch

    # Inference on a few hundred rows a step: one thread, as OpenMP's barriers stall on a busy machine.
    torch.set_num_threads(1)
    console = console or Console(stderr=True)
    # Everything that can fail is checked before the folder is made: the config, the memory, the checkpoint.
    plan = plan_evaluation(args)
    require_memory(
        evaluation_memory(plan),
        "this evaluation",
        plan.config,
        ("env.cattle.count", "eval.batch_size", "eval.trajectory_episodes"),
    )
    factory = _factory(plan)
    if plan.controller == "rl":  # a checkpoint that does not fit this observation fails here
        probe = HerdingEnvCore(plan.env, 1, plan.eval.seed)
        try:
            factory(probe).close()
        finally:
            probe.close()
    started = time.perf_counter()
    rows: list[dict[str, Any]] = []
    ev = plan.eval
    task = plan.env.task.termination
    argv = ["herdctl", "eval", *args, *(["--force"] if force else [])]
    with stop_signals(), contextlib.ExitStack() as stack:
        # The live view's port is bound before the folder is made: a port in use leaves no folder behind.
        live = (
            stack.enter_context(LiveView(ev.live_host, ev.live_port, channels=live_channels()))
            if ev.live
            else None
        )
        with deferred_stops():  # the folder is made and marked running only inside its `with` block
            folder = stack.enter_context(_output_folder(plan, force, argv, split_eval_args(args)[2]))
            mcap = stack.enter_context(McapLogWriter(folder.log_path(formats.EVAL_LOG)))
        mcap.register_json_channel(formats.EVAL_EPISODES, EPISODE_SCHEMA, "herdctl.eval.Episode")
        episode_s = task.episode_steps(plan.env.world) * plan.env.world.env.dt  # a time segment's length
        stream = None  # the live view's per-step stream of the batch in play
        if live is not None:
            stream = LiveStream(live, plan.controller, ev, episode_s, plan.env.world.env.control_hz)
            mcap.mirror_to(stream)
            console.print(
                f"herdctl eval: live view at {live.url} (Foxglove: Open connection, Foxglove WebSocket)",
                soft_wrap=True,  # one line, the address whole, however narrow the terminal
            )
            if ev.live_wait_s > 0 and not live.wait_for_subscriber(ev.live_wait_s, formats.LIVE_SCENE):
                console.print(
                    f"herdctl eval: no Foxglove client subscribed in {ev.live_wait_s:g} s; going on"
                )
        written = 0  # episodes logged so far: the next one's segment (formats.episode_start_s)
        sizes = herd_sizes(plan)
        display = EvalProgress(
            plan.controller,
            ev.drone_counts,
            ev.episodes * len(sizes),  # every herd size plays every drone count's episodes
            task.episode_steps(plan.env.world),
            mode=ev.display,
            interval_s=ev.display_every,
            console=console,
        )
        with display:
            for k, size in enumerate(sizes):
                for batch in run_protocol(
                    factory,
                    with_herd_size(plan.env, size),
                    ev.drone_counts,
                    ev.episodes,
                    ev.seed,
                    batch_size=ev.batch_size,
                    series_hz=ev.series_hz,
                    # Scene topics are named by controller, drones and episode: the first size's only.
                    trajectory_episodes=ev.trajectory_episodes if k == 0 else 0,
                    split=ev.split,
                    progress=display.step,
                    observe=stream,
                ):
                    new = episode_rows(batch, plan.controller, task.collision_distance, ev.min_cow_distance)
                    rows.extend(new)
                    log_batch(mcap, batch, new, plan.controller, ev, written, episode_s)
                    written += len(new)
                    if stream is not None:
                        stream.first_index = written  # the next batch's first segment
        summary = summarise(rows)
        _write_table(folder.path / formats.EPISODES_CSV, rows)
        wall = time.perf_counter() - started
        shield = plan.env.world.shield
        write_atomic(
            folder.path / formats.SUMMARY_JSON,
            json.dumps(
                {
                    "controller": plan.controller,
                    "split": ev.split,
                    "seed": ev.seed,
                    "cattle": plan.env.world.env.cattle.name,
                    "task": plan.env.world.env.goal.task,
                    "goal": to_dict(plan.env.world.env.goal) if plan.env.world.env.goal.enabled else None,
                    "shield": shield.label,
                    "shield_config": to_dict(shield),
                    "wall_s": wall,
                    formats.SUMMARY_ROWS: summary,
                },
                indent=2,
            ),
        )
        at8 = [r for r in summary if r["drone_count"] == 8]
        folder.update(
            extra={
                "wall_s": wall,
                "effectiveness_mean": float(np.mean([r["effectiveness_mean"] for r in summary])),
                **({"effectiveness_8": at8[0]["effectiveness_mean"]} if at8 else {}),
            }
        )
    if plan.run_dir is not None and plan.controller == "rl" and at8:
        _note_best(plan.run_dir, at8[0]["effectiveness_mean"])
    print_summary(summary, table_console())
    return folder.path


def _note_best(run_dir: Path, effectiveness: float) -> None:
    """Keep the best evaluated effectiveness (8 drones) in the trained run's manifest."""
    try:
        run = RunFolder.open(run_dir)
        best = run.manifest.extra.get("best_effectiveness")
        if best is None or effectiveness > best:
            run.update(extra={"best_effectiveness": effectiveness})
    except HerdctlError:
        pass  # the run is still being written by its own process: the eval folder holds the figure


def _write_table(path: Path, rows: list[dict[str, Any]]) -> None:
    with atomic_file(path, newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=[*EPISODE_COLUMNS, *SHIELD_COLUMNS, *HERD_COLUMNS])
        writer.writeheader()
        writer.writerows(rows)
