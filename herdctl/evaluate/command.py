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
import dataclasses
import json
import shutil
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from omegaconf import OmegaConf
from rich.console import Console
from rich.table import Table

from herdctl.config.hydra import compose
from herdctl.config.location import conf_dir
from herdctl.config.mapping import from_mapping, to_container, to_dict
from herdctl.config.schema import DronesConfig, legacy_shield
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
from herdctl.env.config import HerdingEnvConfig, env_config
from herdctl.env.memory import world_memory
from herdctl.errors import ConfigError, HerdctlError
from herdctl.evaluate.config import CONTROLLERS, EvalConfig
from herdctl.evaluate.display import EvalProgress
from herdctl.memory import MemoryEstimate, array_bytes, require_memory
from herdctl.protocol.episodes import episode_rows, summarise
from herdctl.protocol.play import SERIES, BatchResult, ControllerFactory, run_protocol
from herdctl.tracking import McapLogWriter, RunFolder, formats
from herdctl.tracking.atomic import atomic_file, write_atomic
from herdctl.tracking.checkpoint import CheckpointError, latest_checkpoint, read_state
from herdctl.tracking.formats import EPISODE_COLUMNS, HERD_COLUMNS, SHIELD_COLUMNS, STEP_FIELDS
from herdctl.tracking.foxglove import SceneStyle, scene_schema
from herdctl.tracking.live import LiveView
from herdctl.tracking.mcap_log import json_schema
from herdctl.tracking.signals import deferred_stops, stop_signals
from herdctl.world.scenario import SPLITS

# Groups taken from a trained run's own config (the policy was trained for them); overrides may change them.
_RUN_GROUPS = ("env", "drones", "obs", "reward", "termination")


# JSON schema of an /eval/episodes message.
EPISODE_SCHEMA: dict[str, Any] = {
    "title": "herdctl.eval.Episode",
    "type": "object",
    "properties": {
        "controller": {"type": "string"},
        "drone_count": {"type": "integer"},
        "episode": {"type": "integer", "description": "scenario id of the evaluation seed (in its split)"},
        "dt": {"type": "number", "description": "seconds between series samples"},
        "steps": {"type": "integer", "description": "control steps the episode lasted"},
        "ending": {"type": "string"},
        "herd_size": {"type": "integer", "description": "cows in the episode"},
        "shield": {
            "type": "object",
            "description": "the safety shield that was on and what it did in the episode",
            "properties": {
                "name": {"type": "string"},
                "interventions": {"type": "integer"},
                "intervened_drone_steps": {"type": "integer"},
                "mean_change": {"type": "number"},
                "infeasible_steps": {"type": "integer"},
            },
        },
        "series": {
            "type": "object",
            "properties": {name: {"type": "array", "items": {"type": ["number", "null"]}} for name in SERIES},
        },
        "goal": {
            "type": ["object", "null"],
            "description": "task=drive: the goal paddock (centre x, y and radius, m) and the episode's goal "
            "metrics (episodes.csv's HERD_COLUMNS); null without a paddock",
        },
    },
}


# The live view serves every recorded episode's scene and steps on one topic each (herdctl.tracking.live).
LIVE_TOPICS = {formats.EVAL_SCENE_PREFIX: formats.LIVE_SCENE, formats.EVAL_STEP_PREFIX: formats.LIVE_STEPS}

# JSON schema of an /eval/steps message: plain numbers Foxglove's Plot panel plots (formats.STEP_FIELDS).
STEP_SCHEMA: dict[str, Any] = {
    "title": "herdctl.eval.Step",
    "type": "object",
    "properties": {
        "effectiveness": {
            "type": ["number", "null"],
            "description": "% of the herd inside the drones' polygon",
        },
        "centroid_distance": {"type": ["number", "null"], "description": "m, drones' centroid to the herd's"},
        "min_drone_distance": {"type": ["number", "null"], "description": "m, the closest two drones"},
        "min_cow_distance": {"type": ["number", "null"], "description": "m, the closest drone to any cow"},
    },
}


@dataclass(frozen=True)
class EvalPlan:
    """A validated evaluation: what to run and where its results go."""

    controller: str
    config: dict[str, Any]
    env: HerdingEnvConfig
    eval: EvalConfig
    checkpoint: Path | None
    run_dir: Path | None  # the trained run this evaluates, if any
    out: str | None = None  # out=<dir>: the evaluation folder, instead of a new one


def _split(args: Sequence[str]) -> tuple[str | None, str | None, list[str]]:
    run, out, rest = None, None, []
    for arg in args:
        if "=" not in arg:
            raise ConfigError(f"argument {arg!r} is not of the form key=value")
        if arg.lstrip("+~").startswith("hydra."):
            raise ConfigError(
                f"{arg}: eval takes no hydra.* keys (Hydra makes no folder for it: an evaluation goes to "
                "<run>/evals/<time>-<controller>, a baseline's to runs/<date>/<time>-eval-<controller>); "
                "name its folder with out=<folder>"
            )
        if arg.startswith("run="):
            run = arg.split("=", 1)[1]
        elif arg.startswith("out="):
            out = arg.split("=", 1)[1]
        else:
            rest.append(arg)
    return run, out, rest


def _find_checkpoint(target: Path) -> tuple[Path, Path | None]:
    """(checkpoint, its run folder or None) for a run folder or a checkpoint file."""
    if target.is_file():
        run = target.parent.parent if target.parent.name == "checkpoints" else None
        return target, run if run is not None and (run / formats.MANIFEST).is_file() else None
    RunFolder.open(target)  # a clear error for a missing or damaged run folder
    final = target / "checkpoints" / "final.zip"
    checkpoint = final if final.is_file() else latest_checkpoint(target / "checkpoints")
    if checkpoint is None:
        raise CheckpointError(f"run {target} has no checkpoint in {target / 'checkpoints'}: train it first")
    return checkpoint, target


def plan_evaluation(args: Sequence[str]) -> EvalPlan:
    """Compose and validate ``herdctl eval ARGS``."""
    run_arg, out, overrides = _split(args)
    fresh = to_container(compose(overrides))
    controller = str(fresh.get("controller", {}).get("name", "rl"))
    if controller not in CONTROLLERS:
        raise ConfigError(f"controller={controller!r} is unknown: allowed {', '.join(CONTROLLERS)}")
    checkpoint = run_dir = None
    config = fresh
    if run_arg is not None:
        checkpoint, run_dir = _find_checkpoint(Path(run_arg))
        if controller == "rl":
            trained = read_state(checkpoint)["config"]
            config = _with_run_groups(fresh, trained, overrides)
    elif controller == "rl":
        raise ConfigError("controller=rl needs run=<run folder or checkpoint> to evaluate")
    evaluation = from_mapping(EvalConfig, config.get("eval", {}), "eval")
    evaluation.validate()
    config = protocol_config(config, evaluation)
    return EvalPlan(controller, config, env_config(config), evaluation, checkpoint, run_dir, out)


def _with_run_groups(
    fresh: dict[str, Any], trained: dict[str, Any], overrides: Sequence[str]
) -> dict[str, Any]:
    """The trained run's env groups and shield, with the user's overrides of them applied again on top.

    A group override of one of them (``obs=default``) recomposes that group: it is taken from the fresh
    composition, which holds the chosen preset with the user's keys of it. A nested group's choice
    (``env/cattle=moving``) replaces that part of the trained group as this composition made it, and a key
    (``env.cattle.count=32``) is set as given. Overrides that would replace several groups at once
    (``+experiment=...``) or delete a trained key are refused in one line. ``shield=<preset>`` replaces the
    run's shield by that preset; ``shield.<key>=...`` changes the run's. A run saved before the shield group
    gets the shield its ``env.avoidance`` meant (:func:`herdctl.config.schema.legacy_shield`).
    """
    groups = _config_groups()
    merged = dict(fresh)
    recomposed: set[str] = set()
    for override in overrides:
        key = override.partition("=")[0]
        name = key.lstrip("+~")
        if "." in name or name not in groups:
            continue
        if name in _RUN_GROUPS:
            recomposed.add(name)
        elif name not in fresh or name == "experiment":
            raise ConfigError(
                f"eval run=...: {override} would change the trained run's groups (group {name!r} sets keys "
                f"of {', '.join(_RUN_GROUPS)} at once): give those groups or their keys instead"
            )
    for group in _RUN_GROUPS:
        if group in trained and group not in recomposed:
            merged[group] = trained[group]
    keys = [override.partition("=")[0].lstrip("+~") for override in overrides]
    if "shield" not in keys:
        if "shield" in trained:
            merged["shield"] = trained["shield"]
        else:
            merged["shield"] = to_dict(legacy_shield((trained.get("env") or {}).get("avoidance")))
    if isinstance(merged.get("env"), dict):  # env.avoidance: replaced by the shield group
        merged["env"] = {k: v for k, v in merged["env"].items() if k != "avoidance"}
    conf = OmegaConf.create(merged)
    fresh_conf = OmegaConf.create(fresh)
    for override in overrides:
        key, _, value = override.partition("=")
        name = key.lstrip("+")
        group = name.lstrip("~").replace("/", ".").split(".")[0]
        if group not in _RUN_GROUPS or group in recomposed:
            continue
        if name.startswith("~"):
            raise ConfigError(f"eval run=...: {override} cannot delete a key of the trained run's config")
        if "/" in name:  # a nested group's preset (env/cattle=moving): take what the composition chose
            path = name.replace("/", ".")
            OmegaConf.update(conf, path, OmegaConf.select(fresh_conf, path), merge=False)
        elif "." in name:
            OmegaConf.update(conf, name, yaml.safe_load(value))
    for override, key in zip(overrides, keys, strict=True):
        if key.startswith("shield.") and "shield" not in keys:
            OmegaConf.update(conf, key, yaml.safe_load(override.partition("=")[2]))
    return to_container(conf)


def _config_groups() -> set[str]:
    """The config groups of ``conf/`` (its folders), e.g. ``obs``, ``reward``, ``experiment``."""
    return {p.name for p in conf_dir().iterdir() if p.is_dir()}


def evaluation_memory(plan: EvalPlan) -> MemoryEstimate:
    """Estimated memory of an evaluation: a batch of worlds (:func:`herdctl.env.memory.world_memory`), its
    per-step series, and the recorded trajectories of the first episodes (every position, every step)."""
    ev = plan.eval
    env = max((with_herd_size(plan.env, n) for n in herd_sizes(plan)), key=lambda e: e.world.env.cattle.count)
    world = env.world
    batch = min(ev.batch_size, ev.episodes)
    steps = int(round(ev.episode_seconds * world.env.control_hz)) + 1
    parts = [("series", array_bytes(len(SERIES) + 1, steps, batch))]
    if ev.trajectory_episodes:  # the first batch records all its episodes' positions, then keeps some
        positions = world.drones.max + world.env.cattle.count
        parts.append(("trajectories", array_bytes(steps, batch, positions, 2)))
    return world_memory(env, batch) + MemoryEstimate(tuple(parts))


def herd_sizes(plan: EvalPlan) -> tuple[int, ...]:
    """The herd sizes an evaluation plays: ``eval.herd_sizes``, or the config's ``env.cattle.count``."""
    return plan.eval.herd_sizes or (plan.env.world.env.cattle.count,)


def with_herd_size(env: HerdingEnvConfig, size: int) -> HerdingEnvConfig:
    """``env`` with ``size`` cows (validated: a fixed observation of fewer cows is refused by name)."""
    world = env.world
    if world.env.cattle.count == size:
        return env
    cattle = dataclasses.replace(world.env.cattle, count=size)
    world = dataclasses.replace(world, env=dataclasses.replace(world.env, cattle=cattle))
    out = dataclasses.replace(env, world=world)
    out.validate()
    return out


def protocol_config(config: dict[str, Any], evaluation: EvalConfig) -> dict[str, Any]:
    """Slots for the largest drone count and the protocol's episode length."""
    config = json.loads(json.dumps(config))
    config["drones"] = dataclasses.asdict(
        DronesConfig(min=min(evaluation.drone_counts), max=max(evaluation.drone_counts))
    )
    config.setdefault("termination", {})["episode_seconds"] = evaluation.episode_seconds
    return config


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
            stack.enter_context(LiveView(ev.live_host, ev.live_port, LIVE_TOPICS, channels=_live_channels()))
            if ev.live
            else None
        )
        with deferred_stops():  # the folder is made and marked running only inside its `with` block
            folder = stack.enter_context(_output_folder(plan, force, argv, _split(args)[2]))
            mcap = stack.enter_context(McapLogWriter(folder.log_path(formats.EVAL_LOG)))
        mcap.register_json_channel(formats.EVAL_EPISODES, EPISODE_SCHEMA, "herdctl.eval.Episode")
        if live is not None:
            mcap.mirror_to(live)
            console.print(
                f"herdctl eval: live view at {live.url} (Foxglove: Open connection, Foxglove WebSocket)",
                soft_wrap=True,  # one line, the address whole, however narrow the terminal
            )
            if ev.live_wait_s > 0 and not live.wait_for_subscriber(ev.live_wait_s, formats.LIVE_SCENE):
                console.print(
                    f"herdctl eval: no Foxglove client subscribed in {ev.live_wait_s:g} s; going on"
                )
        episode_s = task.episode_steps(plan.env.world) * plan.env.world.env.dt  # a time segment's length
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
                ):
                    new = episode_rows(batch, plan.controller, task.collision_distance, ev.min_cow_distance)
                    rows.extend(new)
                    _log_batch(mcap, batch, new, plan.controller, ev, written, episode_s)
                    written += len(new)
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
    print_summary(summary, Console())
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


def _live_channels() -> list[tuple[str, Any, str]]:
    """The live view's channels, advertised before its server starts so a client can subscribe to them all
    on connecting (herdctl.tracking.live)."""
    return [
        (formats.LIVE_SCENE, scene_schema(), "protobuf"),
        (formats.LIVE_STEPS, json_schema(STEP_SCHEMA), "json"),
        (formats.EVAL_EPISODES, json_schema(EPISODE_SCHEMA), "json"),
    ]


def _log_batch(
    mcap: McapLogWriter,
    batch: BatchResult,
    rows: list[dict[str, Any]],
    controller: str,
    ev: EvalConfig,
    first_index: int,
    episode_s: float,
) -> None:
    """Log a batch's episodes: episode ``j`` on the time segment ``first_index + j``
    (:func:`formats.episode_start_s`, ``episode_s`` long), its scenes and step scalars if it is recorded."""
    stride = batch.fragmentation_stride
    first_id = SPLITS[ev.split].start
    style = SceneStyle.for_controller(controller)
    for j, episode in enumerate(batch.scenario_ids.tolist()):
        start_s = formats.episode_start_s(first_index + j, episode_s)
        row = rows[j]
        last = int(batch.steps[j])
        series = {name: _finite(batch.series[name][: last + 1 : stride, j]) for name in SERIES}
        mcap.write(
            formats.EVAL_EPISODES,
            {
                "controller": controller,
                "drone_count": batch.drone_count,
                "episode": int(episode),
                "dt": batch.dt * stride,
                "steps": last,
                "ending": str(batch.ending[j]),
                "herd_size": batch.herd_size,
                "shield": {"name": row["shield"], **{name: row[name] for name in SHIELD_COLUMNS[1:]}},
                "series": series,
                "goal": _goal_record(batch, j, row),
            },
            start_s,
        )
        if batch.trajectories is not None and episode - first_id < ev.trajectory_episodes:
            topic = formats.eval_scene_topic(controller, batch.drone_count, episode)
            step_topic = formats.eval_step_topic(controller, batch.drone_count, episode)
            mcap.register_json_channel(step_topic, STEP_SCHEMA)
            meta = {"controller": controller, "drones": batch.drone_count, "episode": episode}
            for i, t in enumerate(range(0, last + 1, stride)):
                frame = batch.trajectories[t, j]
                drones, cows = frame[: batch.n_slots], frame[batch.n_slots :]
                mask = ~np.isnan(drones[:, 0])
                at = start_s + t * batch.dt
                mcap.write_scene(
                    topic, at, np.nan_to_num(drones), cows, drone_mask=mask, style=style, metadata=meta
                )
                mcap.write(step_topic, {name: series[name][i] for name in STEP_FIELDS}, at)


def _goal_record(batch: BatchResult, j: int, row: dict[str, Any]) -> dict[str, Any] | None:
    """Episode ``j``'s goal paddock and its goal metrics for its /eval/episodes message (None: none)."""
    if batch.goal_centre is None:
        return None
    return {
        "x": float(batch.goal_centre[j, 0]),
        "y": float(batch.goal_centre[j, 1]),
        "radius": float(batch.goal_radius),
        **{name: row[name] for name in HERD_COLUMNS if name != "task"},
    }


def _finite(values: np.ndarray) -> list[float | None]:
    return [None if not np.isfinite(v) else round(float(v), 4) for v in values]


def print_summary(summary: list[dict[str, Any]], console: Console) -> None:
    shields = sorted({str(r["shield"]) for r in summary if "shield" in r})
    title = "herdctl eval: final effectiveness (%) per drone count"
    table = Table(title=f"{title}, shield={','.join(shields)}" if shields else title)
    columns = (
        "controller",
        "cows",
        "drones",
        "episodes",
        "mean",
        "median",
        "q1",
        "q3",
        "collisions",
        "unsafe",
    )
    for col in (*columns, "closest m", "shielded", "infeasible"):
        table.add_column(col, justify="right")
    for r in summary:
        table.add_row(
            r["controller"],
            str(r.get("herd_size", "-")),
            str(r["drone_count"]),
            str(r["episodes"]),
            f"{r['effectiveness_mean']:.1f}",
            f"{r['effectiveness_median']:.1f}",
            f"{r['effectiveness_q1']:.1f}",
            f"{r['effectiveness_q3']:.1f}",
            str(r["collisions"]),
            str(r["unsafe_episodes"]),
            f"{r['min_drone_distance']:.2f}/{r['min_cow_distance']:.2f}",
            f"{r['interventions_mean']:.0f}" if "interventions_mean" in r else "-",
            str(r.get("infeasible_steps", "-")),
        )
    console.print(table)
    console.print(
        "closest m: drone-drone/drone-cow; shielded: mean steps per episode in which the shield changed a "
        "command; infeasible: steps with an infeasible shield QP, all episodes"
    )
    drive = [r for r in summary if "goal_80_rate" in r]
    if drive:
        table = Table(title="task=drive: the herd in the goal paddock")
        for col in ("controller", "cows", "drones", "episodes", ">=80 % in", ">=90 % in", "in at end %"):
            table.add_column(col, justify="right")
        for col in ("t90 median s", "strays", "peak cow m/s"):
            table.add_column(col, justify="right")
        for r in drive:
            t90 = r["goal_time_90_median_s"]
            table.add_row(
                r["controller"],
                str(r.get("herd_size", "-")),
                str(r["drone_count"]),
                str(r["episodes"]),
                f"{100 * r['goal_80_rate']:.0f} %",
                f"{100 * r['goal_90_rate']:.0f} %",
                f"{100 * r['goal_fraction_final_mean']:.1f}",
                "-" if t90 is None else f"{t90:.1f}",
                f"{r['stray_cows_mean']:.2f}",
                f"{r['max_cow_speed_max']:.2f}",
            )
        console.print(table)
