"""A training run's plan: the composed config validated into its typed parts, each curriculum level's task,
the policy's constructor arguments and the run's estimated memory, all known before anything is built."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

import torch as th
import yaml
from omegaconf import DictConfig, OmegaConf
from omegaconf.errors import OmegaConfBaseException

from herdctl.config.mapping import from_mapping, to_container
from herdctl.config.schema import DronesConfig
from herdctl.env.config import HerdingEnvConfig, TaskConfig, env_config
from herdctl.env.layout import observation_layout
from herdctl.env.memory import slot_size, world_memory
from herdctl.errors import ConfigError
from herdctl.memory import MemoryEstimate, array_bytes, gib, memory_limit
from herdctl.train.config import AlgoConfig, TrainConfig
from herdctl.train.curriculum import CurriculumConfig, LevelConfig, check_reward_preset, curriculum_config


@dataclass(frozen=True)
class TrainingPlan:
    """Everything a training run needs, validated: the composed config and its typed parts."""

    config: dict[str, Any]
    env: HerdingEnvConfig
    curriculum: CurriculumConfig
    algo: AlgoConfig
    train: TrainConfig
    tasks: tuple[TaskConfig, ...]  # one per curriculum level

    @property
    def seed(self) -> int:
        return int(self.config["seed"])

    @property
    def name(self) -> str:
        return str(self.config.get("name", "run"))


def plan_training(cfg: DictConfig | dict[str, Any]) -> TrainingPlan:
    """Validate a composed config for training; :class:`ConfigError` names the first bad key."""
    data = to_container(cfg)
    for group in ("algo", "train", "curriculum"):
        if not isinstance(data.get(group), dict):
            raise ConfigError(f"the config has no {group!r} group: conf/config.yaml must list one")
    algo = from_mapping(AlgoConfig, data["algo"], "algo")
    algo.validate()
    train = from_mapping(TrainConfig, data["train"], "train")
    train.validate()
    curriculum = curriculum_config(data["curriculum"])
    env = env_config(data)
    check_reward_preset(curriculum, env.task.reward.preset)
    tasks = tuple(level_task(data, level, env, curriculum.episode_scale) for level in curriculum.levels)
    train = dataclasses.replace(train, eval=train.eval.resolve(env.world.drones.max))
    seed = data.get("seed")
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ConfigError(f"seed={seed!r} is out of range: allowed a non-negative integer")
    return TrainingPlan(data, env, curriculum, algo, train, tasks)


def whole_episode_steps(plan: TrainingPlan, index: int) -> int:
    """Agent-steps that level ``index`` takes for each of the run's worlds to play one episode to its time
    limit: ``algo.n_worlds`` x the level's mean drone count x its episode length in control steps. A level
    whose budget is below this is spent before most of its episodes could reach the time limit, so its
    success tally sees mostly early endings (failures, or episodes carried over from the level before)."""
    task = plan.tasks[index]
    mean_drones = (task.drones.min + task.drones.max) / 2  # each episode draws its count uniformly
    return int(round(plan.algo.n_worlds * mean_drones * task.termination.episode_steps(plan.env.world)))


def short_levels(plan: TrainingPlan) -> list[tuple[int, int, int]]:
    """``(level index, budget, whole_episode_steps)`` of each trained level whose agent-step budget
    (``promotion.max_timesteps``, after ``curriculum.budget_scale``) is below one episode per world
    (:func:`whole_episode_steps`)."""
    out = []
    for k in range(plan.curriculum.start_level, plan.curriculum.end):
        budget = plan.curriculum.levels[k].promotion.max_timesteps
        need = whole_episode_steps(plan, k)
        if budget < need:
            out.append((k, budget, need))
    return out


def level_task(
    data: dict[str, Any], level: LevelConfig, env: HerdingEnvConfig, episode_scale: float = 1.0
) -> TaskConfig:
    """The task of a curriculum level: the run's config with the level's overrides applied.

    The level's drone range is clipped to the run's (``drones.min``/``drones.max``), so a sweep over
    ``drones.max`` is honoured in every level; its episode length is scaled by ``episode_scale``
    (``curriculum.episode_scale``).
    """
    merged = OmegaConf.create(data)
    OmegaConf.set_struct(merged, True)
    for override in level.overrides:
        key, _, text = override.partition("=")
        try:
            OmegaConf.update(merged, key.strip(), yaml.safe_load(text), merge=False)
        except OmegaConfBaseException as exc:
            raise ConfigError(f"curriculum level {level.name!r}: cannot apply {override!r} ({exc})") from exc
    try:
        task = env_config(merged).task
    except ConfigError as exc:
        raise ConfigError(f"curriculum level {level.name!r}: {exc}") from exc
    run = env.world.drones
    hi = min(task.drones.max, run.max)
    lo = min(max(task.drones.min, run.min), hi)
    task = dataclasses.replace(task, drones=DronesConfig(min=lo, max=hi))
    if episode_scale != 1.0:
        seconds = task.termination.episode_seconds * episode_scale
        task = dataclasses.replace(
            task, termination=dataclasses.replace(task.termination, episode_seconds=seconds)
        )
    task.validate(env.world)
    return task


def policy_kwargs(algo: AlgoConfig, actor_obs_dim: int, critic_zero_inputs: int = 0) -> dict[str, Any]:
    """The policy's constructor arguments for a run of ``algo`` (also what a checkpoint must fit);
    ``critic_zero_inputs``: the global state's last values that an option added (:func:`critic_added`),
    which start with zero weights so the run starts from the networks of a run without them (named only
    when there are some, so that a checkpoint without them still loads in a herdctl that predates them)."""
    return {
        "actor_obs_dim": actor_obs_dim,
        **({"critic_zero_inputs": critic_zero_inputs} if critic_zero_inputs else {}),
        "net_arch": {"pi": list(algo.actor_net), "vf": list(algo.critic_net)},
        "activation_fn": th.nn.Tanh if algo.activation == "tanh" else th.nn.ReLU,
        "log_std_init": algo.log_std_init,
        "ortho_init": algo.ortho_init,
    }


def critic_added(env: HerdingEnvConfig) -> int:
    """Values at the end of the global state that an option adds to the critic's input: the success hold
    with ``obs.critic_clocks`` (herdctl/env/layout.py), else none."""
    return 1 if env.obs.critic_clocks else 0


def training_memory(plan: TrainingPlan) -> MemoryEstimate:
    """Estimated memory of a run of ``plan``: its worlds (:func:`herdctl.env.memory.world_memory`), the
    rollout buffer (SB3's arrays, their flattened copies and the minibatch tensors of the flying rows:
    three times the observations), the networks with their gradients and Adam's moments, and the copy of
    the last observations a rollout boundary keeps."""
    a = plan.algo
    slots = a.n_worlds * plan.env.world.drones.max
    slot = slot_size(plan.env)
    actor = observation_layout(plan.env.obs, plan.env.world).size
    weights = 0
    for sizes, inputs in ((a.actor_net, actor), (a.critic_net, slot)):
        for size in sizes:
            weights += (inputs + 1) * size
            inputs = size
        weights += inputs + 1
    return world_memory(plan.env, a.n_worlds, vec_env=True) + MemoryEstimate(
        (
            ("rollout buffer", 3 * array_bytes(a.n_steps, slots, slot + 10, itemsize=4)),
            ("networks", 4 * array_bytes(weights, itemsize=4)),
            ("rollout boundary", array_bytes(slots, slot, itemsize=4)),
        )
    )


# The keys that size a run's memory: an error for a run too big for the machine names them.
SIZE_KEYS = ("env.cattle.count", "drones.max", "algo.n_worlds", "algo.n_steps")


def training_memory_line(plan: TrainingPlan) -> str:
    """A log line: the run's estimated memory and the limit it was checked against."""
    estimate = training_memory(plan)
    limit, source = memory_limit(plan.config)
    bound = "no known limit" if limit is None else f"{gib(limit)} {source}"
    return f"memory estimate {gib(estimate.total)} ({estimate.describe()}) of {bound}"
