"""What ``herdctl eval`` evaluates, decided before anything runs: the controller, the checkpoint and its run,
the composed config (a trained run's own groups under the user's overrides), the protocol's settings, the
herd sizes and the memory it needs (:func:`plan_evaluation`)."""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml
from omegaconf import OmegaConf

from herdctl.config.hydra import compose
from herdctl.config.location import conf_dir
from herdctl.config.mapping import from_mapping, to_container, to_dict
from herdctl.config.schema import DronesConfig, legacy_shield
from herdctl.env.config import HerdingEnvConfig, env_config
from herdctl.env.memory import world_memory
from herdctl.errors import ConfigError
from herdctl.evaluate.config import CONTROLLERS, EvalConfig
from herdctl.memory import MemoryEstimate, array_bytes
from herdctl.protocol.play import SERIES
from herdctl.tracking import RunFolder, formats
from herdctl.tracking.checkpoint import CheckpointError, latest_checkpoint, read_state

# Groups taken from a trained run's own config (the policy was trained for them); overrides may change them.
_RUN_GROUPS = ("env", "drones", "obs", "reward", "termination")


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


def split_eval_args(args: Sequence[str]) -> tuple[str | None, str | None, list[str]]:
    """``herdctl eval`` arguments as ``(run=, out=, the rest)``; anything not ``key=value``, and any
    ``hydra.*`` key, is refused by name."""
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
    run_arg, out, overrides = split_eval_args(args)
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
            config = _with_task_episodes(config, trained, overrides)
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


def _with_task_episodes(
    config: dict[str, Any], trained: dict[str, Any], overrides: Sequence[str]
) -> dict[str, Any]:
    """A drive run (``task=drive``: its env has a goal paddock) is evaluated on its task's episodes: the
    trained config's ``eval.episode_seconds`` (180 s), which the fresh composition, without ``task=drive``,
    would set to the encirclement protocol's 80 s. An ``eval.episode_seconds=`` override still wins."""
    goal = ((trained.get("env") or {}).get("goal") or {}).get("task")
    given = any(o.partition("=")[0].lstrip("+") == "eval.episode_seconds" for o in overrides)
    seconds = (trained.get("eval") or {}).get("episode_seconds")
    if goal != "drive" or given or seconds is None:
        return config
    return {**config, "eval": {**config.get("eval", {}), "episode_seconds": seconds}}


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
