"""Typed configuration of the herding environment: observation, rewards, terminations.

Three Hydra groups hold the values (``conf/obs/``, ``conf/reward/``, ``conf/termination/``); these frozen
dataclasses hold the schema, loaded with :func:`herdctl.config.mapping.from_mapping` (unknown keys and wrong
types are rejected by name) and checked by ``validate`` (ranges). The parts a curriculum level changes, reward
weights and parameters, termination thresholds, the episode length and the drone count range, form a
:class:`TaskConfig` that :meth:`herdctl.env.HerdingEnvCore.set_task` swaps at runtime; the observation
layout is fixed for the life of an environment, since a policy's input size depends on it.
"""

from __future__ import annotations

import dataclasses
import functools
from dataclasses import dataclass, field
from typing import Any

from omegaconf import DictConfig

from herdctl.config.defaults import conf_defaults, preset_config
from herdctl.config.mapping import from_mapping, require, require_non_negative, require_positive
from herdctl.config.schema import MAX_DRONES, DronesConfig, WorldConfig


# -- observation ---------------------------------------------------------------------------------------------
@dataclass(frozen=True)
@conf_defaults("obs")
class ObservationConfig:
    """The actor's observation, paper eq. (8) and section 3.6 (layout in :mod:`herdctl.env.layout`). The
    keys, their units and defaults: ``conf/obs/default.yaml``."""

    neighbour_drones: int
    neighbour_flags: bool
    neighbour_velocity: bool
    active_flag: bool
    nearby_cattle: int | None
    action_buffer_seconds: float
    angle_scale: float
    rate_scale: float
    drone_range: float
    cattle_range: float
    state_range: float
    critic_clocks: bool
    goal: bool

    def validate(self, world: WorldConfig, prefix: str = "obs") -> None:
        require(
            isinstance(self.critic_clocks, bool),
            f"{prefix}.critic_clocks",
            self.critic_clocks,
            "true or false (the success hold's progress in the critic's global state)",
        )
        require(
            isinstance(self.goal, bool),
            f"{prefix}.goal",
            self.goal,
            "true or false (the goal paddock's centre in the observation and the global state)",
        )
        require(
            not self.goal or world.env.goal.enabled,
            f"{prefix}.goal",
            self.goal,
            "false unless the world has a goal paddock (task=drive)",
        )
        require(
            0 <= self.neighbour_drones <= MAX_DRONES,
            f"{prefix}.neighbour_drones",
            self.neighbour_drones,
            f"an integer in [0, {MAX_DRONES}] (slots beyond the other drones that fly are padded)",
        )
        cows = world.env.cattle.count
        if self.nearby_cattle is not None:
            require(
                1 <= self.nearby_cattle <= cows,
                f"{prefix}.nearby_cattle",
                self.nearby_cattle,
                f"null (the whole herd) or an integer in [1, env.cattle.count = {cows}]",
            )
        require_non_negative(self, prefix, action_buffer_seconds="s")
        require_positive(
            self, prefix, angle_scale="", rate_scale="", drone_range="", cattle_range="", state_range=""
        )

    def cattle_slots(self, world: WorldConfig) -> int:
        """Cows in the observation: ``nearby_cattle``, or the whole herd when it is None."""
        return world.env.cattle.count if self.nearby_cattle is None else self.nearby_cattle

    def action_buffer_steps(self, world: WorldConfig) -> int:
        """action_buffer_size of eq. (8): ``round(action_buffer_seconds * control_hz)`` past actions."""
        return int(round(self.action_buffer_seconds * world.env.control_hz))


# -- rewards -------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
@conf_defaults("reward.drone_cattle")
class DroneCattleSpacingConfig:
    """The parameters of paper eq. (2)-(3) (its section 4.1 values in every preset but ``authors``);
    ``nearest_cows`` says which cows a drone scores."""

    a: float  # A, positive amplification
    b: float  # B, negative amplification
    c: float  # m, width of the positive Gaussian
    k: float  # m, width of the negative Gaussian
    d: float  # m, positive peak offset
    r0: float  # m, piecewise threshold
    lam: float  # 1/m, exponential decay lambda
    nearest_cows: int  # a drone's term is the mean of f over its this many nearest cows

    def validate(self, world: WorldConfig, prefix: str) -> None:
        require_positive(self, prefix, c="m", k="m", r0="m")
        require_non_negative(self, prefix, lam="1/m")
        cows = world.env.cattle.count
        require(
            1 <= self.nearest_cows <= cows,
            f"{prefix}.nearest_cows",
            self.nearest_cows,
            f"an integer in [1, env.cattle.count = {cows}]",
        )


@dataclass(frozen=True)
@conf_defaults("reward.drone_drone")
class DroneDroneSpacingConfig:
    """The parameters of paper eq. (4)-(7); the paper gives d*, sigma, r_coll and r_L (section 4.1), not
    P_coll or r_max (see :func:`herdctl.env.rewards.drone_drone_spacing`)."""

    d_star: float  # m, desired inter-drone distance
    sigma: float  # m, width of the Gaussian G
    r_coll: float  # m, collision-penalty threshold
    p_coll: float  # P_coll, collision penalty at r = 0 (herdctl)
    r_l: float  # m, start of the long-range penalty L
    r_max: float  # m, L reaches -1 here (herdctl: the isolation distance)
    neighbours: int  # a drone's term is the mean of R over its this many nearest drones
    long_range_gain: float  # L of eq. (7) times this (the authors' code: 0.3; paper: 1)
    distance_bonus: float  # + this x (1 - |r - d*|) (the authors' code: 0.1; not in eq. 4)

    def validate(self, world: WorldConfig, prefix: str) -> None:
        require_positive(self, prefix, d_star="m")
        require_non_negative(self, prefix, long_range_gain="")
        require_positive(self, prefix, sigma="m", r_coll="m")
        require_non_negative(self, prefix, p_coll="", r_l="m")
        require(self.r_max > self.r_l, f"{prefix}.r_max", self.r_max, f"> r_l ({self.r_l} m)")
        require(
            1 <= self.neighbours <= MAX_DRONES,
            f"{prefix}.neighbours",
            self.neighbours,
            f"an integer in [1, {MAX_DRONES}] (with fewer other drones flying, the mean is over those)",
        )


@dataclass(frozen=True)
@conf_defaults("reward.drone_drone_simple")
class SimpleSpacingConfig:
    """The authors' code's piecewise-linear drone spacing reward (``CattleAviary.SimpleSpacingReward``; not
    in the paper): +1 within ``d* (1 +- tolerance)``, falling linearly to -1 at 0 and at ``max_range``."""

    tolerance: float  # fraction of d* (the authors' level tolerance)
    max_range: float  # m, -1 here (the authors' code)

    def validate(self, prefix: str, d_star: float) -> None:
        require(0 < self.tolerance < 1, f"{prefix}.tolerance", self.tolerance, "(0, 1)")
        upper = d_star * (1.0 + self.tolerance)
        require(
            self.max_range > upper,
            f"{prefix}.max_range",
            self.max_range,
            f"> d* (1 + tolerance) = {upper:g} m",
        )


@dataclass(frozen=True)
@conf_defaults("reward.centroid")
class CentroidConfig:
    """Section 3.3's centroid term: the step's progress of the drones' centroid towards the herd's, divided
    by the largest progress a step allows, times ``gain``, clipped to [-1, 1]."""

    gain: float  # [-] the authors' code: 5 (so 20 % of top speed already scores 1)
    include_cattle_speed: bool  # the largest progress is (drone + cow top speed) dt; else the
    #                             drone's top speed x dt alone (the authors' code)

    def validate(self, prefix: str) -> None:
        require_positive(self, prefix, gain="")


@dataclass(frozen=True)
@conf_defaults("reward.centring")
class CentringConfig:
    """herdctl's optional centring term ``exp(-distance / scale)`` (docs/facts.md section 7); weight 0 in
    paper."""

    scale: float  # m

    def validate(self, prefix: str) -> None:
        require_positive(self, prefix, scale="m")


@dataclass(frozen=True)
@conf_defaults("reward.ring")
class RingConfig:
    """herdctl's ring preset (docs/facts.md section 7): the drones' ring follows the herd.

    The ring's radius is the herd's radius (its farthest cow from its centroid) plus ``standoff``, so the
    standoff is measured from the herd's edge; the desired spacing is the side of the regular polygon of the
    active drones on that ring, ``d* = 2 R sin(pi / N)`` (about ``2 pi R / N`` for many drones).
    """

    standoff: float  # m, the ring's distance beyond the herd's edge
    radius_scale: float  # m, decay length of the ring term exp(-|r - R| / scale)
    spacing_sigma: float  # fraction of d*, width of the spacing Gaussian
    spacing_neighbours: int  # a drone's spacing term is the mean over its this many nearest drones
    safety_distance: float  # m, the proximity penalty -(1 - r / this)^2 starts here

    def validate(self, prefix: str) -> None:
        require_non_negative(self, prefix, standoff="m")
        require_positive(self, prefix, radius_scale="m", spacing_sigma="")
        require(
            1 <= self.spacing_neighbours <= MAX_DRONES - 1,
            f"{prefix}.spacing_neighbours",
            self.spacing_neighbours,
            f"an integer in [1, {MAX_DRONES - 1}]",
        )
        require_positive(self, prefix, safety_distance="m")


@dataclass(frozen=True)
@conf_defaults("reward.terminal")
class TerminalBonusConfig:
    """The bonus of an episode that ends without failure (paper section 4.1): a centroid part and a herding
    part. Only the 1.5 x distance penalty is the paper's number; the rest are herdctl's choice."""

    reach_distance: float  # m, the drones "reached the cattle centroid" within this distance
    reached_bonus: float  # bonus when they did
    distance_penalty: float  # 1/m, else minus this times the centroid distance (paper: 1.5)
    herded_all_bonus: float  # every cow enclosed; a fraction f in (0, 1) earns f times this
    herded_none_penalty: float  # no cow enclosed
    on_time_limit: bool  # also paid when the time limit ends an episode (herdctl); False: only on a
    #                      success ending (paper 4.1: "when a training episode was successfully
    #                      terminated")
    success_bonus: float  # the authors' code: a flat bonus on a success ending of a level without an
    #                       effectiveness test (50) ...
    effectiveness_bonus: float  # ... and this x effectiveness (%) on one with (2); both paid on success only

    def validate(self, prefix: str) -> None:
        require_non_negative(self, prefix, reach_distance="m", distance_penalty="")


@dataclass(frozen=True)
@conf_defaults("reward.weights")
class RewardWeightsConfig:
    """Weights of the normalised terms (paper section 4.1: centroid 1.0, drone-drone 0.8, drone-cattle
    0.6)."""

    centroid: float
    drone_drone: float
    drone_cattle: float
    centring: float  # herdctl, off in the paper
    terminal: float  # herdctl, the paper gives the bonus no weight
    failure: float  # herdctl, the paper names no failure penalty
    ring: float  # herdctl ring preset: distance to the ring around the herd's edge
    ring_spacing: float  # herdctl ring preset: spacing to the ring's neighbours, d* from the herd
    enclosure: float  # herdctl ring preset: fraction of cows enclosed this step
    proximity: float  # herdctl ring preset: penalty for a drone nearer than the safety distance
    alive: float  # herdctl ring preset: 1 per flying drone and step
    time_limit: float  # -this when the time limit ends an episode (the authors' code: 50, as failure)
    drone_drone_simple: float  # the authors' code's piecewise-linear spacing reward (not in the paper)
    shield_intervention: float  # herdctl: -1 per drone and step whose command the shield changed
    shield_change: float  # herdctl: minus the shield's change of the command / top speed
    goal_progress: float  # herdctl, task=drive: the herd centroid's progress to the goal paddock
    goal_fraction: float  # herdctl, task=drive: share of the herd inside the paddock this step

    def as_dict(self) -> dict[str, float]:
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}

    @classmethod
    def only(cls, **weights: float) -> RewardWeightsConfig:
        """The ``weights`` given, every other weight 0: ``RewardWeightsConfig.only(ring=1.0)`` rewards the
        ring term alone."""
        return cls(**({f.name: 0.0 for f in dataclasses.fields(cls)} | weights))


@dataclass(frozen=True)
@conf_defaults("reward")
class RewardConfig:
    """Every reward parameter (``conf/reward/``); formulas in :mod:`herdctl.env.rewards`. Its defaults are
    the default config's preset (``reward=ring``); :func:`paper_reward` is the paper's."""

    preset: str  # the conf/reward/ preset these values come from (a curriculum may need one)
    weights: RewardWeightsConfig
    normalise: bool  # the spacing terms divided by their peak and clipped to [-1, 1] (paper 3.3);
    #                  False: their raw values (the authors' code)
    team_average: bool  # every drone gets its world's mean of the spacing terms (the authors' code:
    #                     one reward for the whole team); False: each drone its own
    centroid: CentroidConfig
    drone_cattle: DroneCattleSpacingConfig
    drone_drone: DroneDroneSpacingConfig
    drone_drone_simple: SimpleSpacingConfig
    centring: CentringConfig
    ring: RingConfig
    terminal: TerminalBonusConfig

    def validate(self, world: WorldConfig, prefix: str = "reward") -> None:
        self.drone_cattle.validate(world, f"{prefix}.drone_cattle")
        self.drone_drone.validate(world, f"{prefix}.drone_drone")
        self.drone_drone_simple.validate(f"{prefix}.drone_drone_simple", self.drone_drone.d_star)
        self.centroid.validate(f"{prefix}.centroid")
        self.centring.validate(f"{prefix}.centring")
        self.ring.validate(f"{prefix}.ring")
        self.terminal.validate(f"{prefix}.terminal")
        for name in ("goal_progress", "goal_fraction"):
            weight = getattr(self.weights, name)
            require(
                weight == 0.0 or world.env.goal.enabled,
                f"{prefix}.weights.{name}",
                weight,
                "0 unless the world has a goal paddock (task=drive)",
            )


@functools.cache
def paper_reward() -> RewardConfig:
    """The paper's reward parameters, ``conf/reward/paper.yaml`` (paper sections 3.3-3.4 and 4.1, the
    authors' code where the paper is silent): what the reward functions of :mod:`herdctl.env.rewards` use
    for a parameter a caller leaves out."""
    return preset_config(RewardConfig, "reward", "reward/paper")


# -- terminations --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
@conf_defaults("termination")
class TerminationConfig:
    """When an episode ends (docs/facts.md section 2): failures and success terminate, the time limit
    truncates.

    Success is off unless a success key is set; ``success_effectiveness`` then costs one winding-number
    test of every world per step. The keys, their units and defaults: ``conf/termination/default.yaml``.
    """

    collision_distance: float
    isolation_distance: float
    centroid_distance: float
    altitude_error: float
    episode_seconds: float
    success_effectiveness: float | None
    success_centroid_distance: float | None
    success_spacing_tolerance: float | None
    success_spacing_hold: float
    success_strict: bool
    success_goal_fraction: float | None  # [-] task=drive: ... and this share of the herd is in the goal

    def validate(self, world: WorldConfig, prefix: str = "termination") -> None:
        require_non_negative(self, prefix, collision_distance="m")
        require_positive(self, prefix, isolation_distance="m", centroid_distance="m", altitude_error="")
        hz = world.env.control_hz
        require(
            self.episode_seconds * hz >= 1,
            f"{prefix}.episode_seconds",
            self.episode_seconds,
            f">= one control period (1 / env.control_hz = {1.0 / hz:g} s)",
        )
        if self.success_effectiveness is not None:
            require(
                0 <= self.success_effectiveness <= 100,
                f"{prefix}.success_effectiveness",
                self.success_effectiveness,
                "null (off) or a percentage in [0, 100]",
            )
        if self.success_centroid_distance is not None:
            require(
                self.success_centroid_distance > 0,
                f"{prefix}.success_centroid_distance",
                self.success_centroid_distance,
                "null (off) or > 0 m",
            )
        if self.success_spacing_tolerance is not None:
            require(
                0 < self.success_spacing_tolerance < 1,
                f"{prefix}.success_spacing_tolerance",
                self.success_spacing_tolerance,
                "null (off) or a fraction of d* in (0, 1)",
            )
        if self.success_goal_fraction is not None:
            require(
                0 < self.success_goal_fraction <= 1,
                f"{prefix}.success_goal_fraction",
                self.success_goal_fraction,
                "null (off) or a fraction in (0, 1]",
            )
            require(
                world.env.goal.enabled,
                f"{prefix}.success_goal_fraction",
                self.success_goal_fraction,
                "null unless the world has a goal paddock (task=drive)",
            )
        require_non_negative(self, prefix, success_spacing_hold="s")

    def without_success(self) -> TerminationConfig:
        """This config with every success test off: episodes run to their end or a failure (evaluation)."""
        return dataclasses.replace(
            self,
            success_effectiveness=None,
            success_centroid_distance=None,
            success_spacing_tolerance=None,
            success_goal_fraction=None,
        )

    def episode_steps(self, world: WorldConfig) -> int:
        """The time limit in control steps: ``round(episode_seconds * control_hz)``."""
        return max(1, int(round(self.episode_seconds * world.env.control_hz)))


# -- aggregates ----------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class TaskConfig:
    """What a curriculum level may change at runtime: rewards, terminations (with the episode length) and
    the drone count range (within the environment's drone slots)."""

    reward: RewardConfig = field(default_factory=RewardConfig)
    termination: TerminationConfig = field(default_factory=TerminationConfig)
    drones: DronesConfig = field(default_factory=DronesConfig)

    def validate(self, world: WorldConfig) -> None:
        self.drones.validate("drones")
        slots = world.drones.max
        require(
            self.drones.max <= slots,
            "drones.max",
            self.drones.max,
            f"<= the environment's drone slots ({slots})",
        )
        self.reward.validate(world)
        self.termination.validate(world)


@dataclass(frozen=True)
class HerdingEnvConfig:
    """Everything a herding environment needs: the world, the observation and the task."""

    world: WorldConfig = field(default_factory=WorldConfig)
    obs: ObservationConfig = field(default_factory=ObservationConfig)
    task: TaskConfig = field(default_factory=TaskConfig)

    def validate(self) -> None:
        self.world.validate()
        self.obs.validate(self.world)
        self.task.validate(self.world)


def task_config(cfg: DictConfig | dict[str, Any]) -> TaskConfig:
    """The :class:`TaskConfig` of a composed config (groups reward, termination, drones), unvalidated.

    For a curriculum level: compose the run's config with the level's overrides and pass the result to
    :meth:`herdctl.env.HerdingEnvCore.set_task`, which validates it against the environment (its drone
    slots stay those the environment was built with).
    """
    from herdctl.config.mapping import to_container

    data = to_container(cfg)
    return TaskConfig(
        reward=from_mapping(RewardConfig, data.get("reward") or {}, "reward"),
        termination=from_mapping(TerminationConfig, data.get("termination") or {}, "termination"),
        drones=from_mapping(DronesConfig, data.get("drones") or {}, "drones"),
    )


def env_config(cfg: DictConfig | dict[str, Any]) -> HerdingEnvConfig:
    """The validated :class:`HerdingEnvConfig` of a composed config (groups env, drones, obs, reward,
    termination). The task's drone count range starts as the ``drones`` group."""
    from herdctl.config.mapping import to_container
    from herdctl.config.schema import world_config

    world = world_config(cfg)
    data = to_container(cfg)
    config = HerdingEnvConfig(
        world=world,
        obs=from_mapping(ObservationConfig, data.get("obs") or {}, "obs"),
        task=task_config(data),
    )
    config.validate()
    return config
