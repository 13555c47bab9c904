"""The typed schemas of the world's config: backends, drones, pybullet, spawns, the safety shield, the goal,
the drone count, and the root keys (the herd's own are in :mod:`herdctl.config.cattle`).

YAML under ``conf/`` holds the values; these dataclasses hold the schema: types and allowed ranges.
:func:`herdctl.config.mapping.from_mapping` builds one from a composed mapping, each ``validate`` rejects
values out of range, and :func:`herdctl.config.defaults.conf_defaults` gives each its defaults from the YAML.
"""

from __future__ import annotations

import typing
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from omegaconf import DictConfig

from herdctl.config.cattle import CattleConfig
from herdctl.config.defaults import conf_defaults, preset_config
from herdctl.config.mapping import (
    from_mapping,
    require,
    require_at_least,
    require_non_negative,
    require_positive,
    to_container,
)
from herdctl.errors import ConfigError

# Drone backends that can be selected with ``env.backend``.
BACKENDS: tuple[str, ...] = ("kinematic", "pybullet")
# How drones are placed at an episode's start (``env.scenario.drone_spawn``, herdctl.world.scenario).
DRONE_SPAWNS: tuple[str, ...] = ("box", "grid")
# What the herd's spawn distance is measured from (``env.scenario.herd_origin``).
HERD_ORIGINS: tuple[str, ...] = ("origin", "drones")


@dataclass(frozen=True)
@conf_defaults("env.drone")
class DroneConfig:
    """Drone flight limits and the kinematic backend's response."""

    max_speed: float
    altitude: float
    time_constant: float
    max_acceleration: float

    def validate(self, prefix: str) -> None:
        require_positive(
            self, prefix, max_speed="m/s", altitude="m", time_constant="s", max_acceleration="m/s^2"
        )


def _is_whole_multiple(rate: float, base: float) -> bool:
    """True when ``rate / base`` is a whole number >= 1 (to rounding)."""
    ratio = rate / base
    return round(ratio) >= 1 and abs(ratio - round(ratio)) < 1e-9 * max(1.0, ratio)


def _require_vector(
    values: tuple[float, ...], key: str, allowed: str, ok: typing.Callable[[float], bool]
) -> None:
    for axis, value in zip("xyz", values, strict=True):
        require(ok(value), f"{key}[{axis}]", value, allowed)


@dataclass(frozen=True)
@conf_defaults("env.pybullet")
class PybulletConfig:
    """The pybullet quadrotor backend: Crazyflie 2.x motors and its cascaded PID (docs/facts.md section 3).

    Velocity command -> thrust vector (velocity loop in x, y; altitude loop in z) -> attitude loop -> motor
    PWM -> rpm. In velocity mode the horizontal position setpoint is the drone's own position (as in the
    authors' velocity-controlled environment), so DSLPIDControl's x/y force P and I gains have no role and are
    not
    keys; the z ones hold the altitude. Vectors are per body axis (x, y, z).
    """

    gui: bool
    attitude_hz: float
    velocity_gain: tuple[float, float, float]
    altitude_gain: float
    altitude_integral_gain: float
    altitude_integral_limit: float
    max_tilt: float
    attitude_gain: tuple[float, float, float]
    attitude_integral_gain: tuple[float, float, float]
    attitude_rate_gain: tuple[float, float, float]
    attitude_integral_limit: tuple[float, float, float]
    max_torque_pwm: float
    thrust_coefficient: float
    torque_coefficient: float
    pwm_to_rpm_scale: float
    pwm_to_rpm_offset: float
    pwm_min: float
    pwm_max: float

    def validate(self, prefix: str) -> None:
        require(0 < self.attitude_hz <= 10000, f"{prefix}.attitude_hz", self.attitude_hz, "(0, 10000] Hz")
        _require_vector(self.velocity_gain, f"{prefix}.velocity_gain", "> 0", lambda v: v > 0)
        require_positive(self, prefix, altitude_gain="N/m")
        require_non_negative(self, prefix, altitude_integral_gain="N/(m s)")
        require_non_negative(self, prefix, altitude_integral_limit="m s")
        require(0 < self.max_tilt < 90, f"{prefix}.max_tilt", self.max_tilt, "(0, 90) deg")
        _require_vector(self.attitude_gain, f"{prefix}.attitude_gain", "> 0", lambda v: v > 0)
        _require_vector(
            self.attitude_integral_gain, f"{prefix}.attitude_integral_gain", ">= 0", lambda v: v >= 0
        )
        _require_vector(self.attitude_rate_gain, f"{prefix}.attitude_rate_gain", ">= 0", lambda v: v >= 0)
        _require_vector(
            self.attitude_integral_limit, f"{prefix}.attitude_integral_limit", ">= 0", lambda v: v >= 0
        )
        require_positive(
            self,
            prefix,
            max_torque_pwm="PWM",
            thrust_coefficient="N/rpm^2",
            torque_coefficient="N m/rpm^2",
            pwm_to_rpm_scale="",
        )
        require_non_negative(self, prefix, pwm_min="PWM")
        require(self.pwm_max > self.pwm_min, f"{prefix}.pwm_max", self.pwm_max, f"> pwm_min ({self.pwm_min})")
        require(
            self.pwm_to_rpm_scale * self.pwm_min + self.pwm_to_rpm_offset >= 0,
            f"{prefix}.pwm_to_rpm_offset",
            self.pwm_to_rpm_offset,
            f"an offset that keeps the rpm at pwm_min ({self.pwm_min}) >= 0",
        )


@dataclass(frozen=True)
@conf_defaults("env.scenario")
class ScenarioConfig:
    """Spawn distribution of an episode (docs/facts.md section 2)."""

    herd_distance_min: float
    herd_distance_max: float
    herd_origin: str
    herd_half_width: float
    cow_min_separation: float
    drone_spawn: str
    drone_spawn_half_width: float
    drone_min_separation: float
    drone_grid_spacing: float
    spawn_clearance: float

    def validate(self, prefix: str) -> None:
        require_non_negative(self, prefix, herd_distance_min="m")
        require_non_negative(self, prefix, spawn_clearance="m")
        require(
            self.herd_distance_max >= self.herd_distance_min,
            f"{prefix}.herd_distance_max",
            self.herd_distance_max,
            f">= herd_distance_min ({self.herd_distance_min} m)",
        )
        if self.herd_origin not in HERD_ORIGINS:
            raise ConfigError(
                f"{prefix}.herd_origin={self.herd_origin!r} is unknown: allowed {', '.join(HERD_ORIGINS)}"
            )
        require_positive(self, prefix, herd_half_width="m")
        require_non_negative(self, prefix, cow_min_separation="m")
        require_positive(self, prefix, drone_spawn_half_width="m")
        require_non_negative(self, prefix, drone_min_separation="m")
        if self.drone_spawn not in DRONE_SPAWNS:
            raise ConfigError(
                f"{prefix}.drone_spawn={self.drone_spawn!r} is unknown: allowed {', '.join(DRONE_SPAWNS)}"
            )
        require_positive(self, prefix, drone_grid_spacing="m")


# The shield's solvers (``shield.solver``): exact enumeration per drone in a compiled loop, or DAQP one
# problem at a time on polygons. Configs saved before the compiled loop (solver "numpy", the same answers
# batched in NumPy) read as "exact" (world_config below).
SHIELD_SOLVERS: tuple[str, ...] = ("exact", "daqp")


@dataclass(frozen=True)
@conf_defaults("shield")
class ShieldConfig:
    """The safety shield on every controller's velocity commands (``conf/shield/``; herdctl, the paper names
    such a layer as future work). :mod:`herdctl.world.shield` has the barriers and the QP.

    Each flying drone's command is changed as little as possible (a QP over the planar command) so that
    braking-distance barriers hold to every drone (``drones``) and every cow (``cattle``) within its
    ``sensing_range``, inside its speed and acceleration bounds. The defaults are the default config's
    preset (``shield=drones``: drone-drone barriers only); ``shield=off`` is the paper's world.
    """

    drones: bool  # barriers between drones
    cattle: bool  # barriers between drones and cows
    drone_distance: float  # m, minimum drone-drone distance kept
    cow_distance: float  # m, minimum drone-cow distance kept
    margin: float  # m, added to both distances inside the barriers
    braking_acceleration: float  # m/s^2, deceleration each drone budgets for (<= its max_acceleration)
    decay_rate: float  # 1/s, alpha of h_dot >= -alpha h
    sensing_range: float  # m, drones and cows within this get a barrier each; farther ones none
    cow_speed: float | None  # m/s, a cow is taken to come straight at the drone this fast; None: its top
    solver: str  # exact: enumeration, compiled per drone; daqp: one C call per problem (SHIELD_SOLVERS)
    polygon_sides: int  # daqp only: the speed and acceleration discs as inscribed polygons
    tolerance: float  # m/s, a command that meets every barrier within this passes unchanged

    @property
    def enabled(self) -> bool:
        """Whether any barrier is on."""
        return self.drones or self.cattle

    @property
    def label(self) -> str:
        """``off``, ``drones`` (drone-drone barriers), ``cattle`` (drone-cow only) or ``full`` (both): the
        name that manifests, summaries and tables record."""
        return {(False, False): "off", (True, False): "drones", (False, True): "cattle"}.get(
            (self.drones, self.cattle), "full"
        )

    def validate(self, prefix: str = "shield") -> None:
        require_positive(self, prefix, drone_distance="m", cow_distance="m")
        require_non_negative(self, prefix, margin="m")
        require_positive(self, prefix, braking_acceleration="m/s^2", decay_rate="1/s")
        reach = max(self.drone_distance, self.cow_distance) + self.margin
        require(
            self.sensing_range > reach,
            f"{prefix}.sensing_range",
            self.sensing_range,
            f"> the largest distance kept plus margin ({reach:g} m)",
        )
        if self.cow_speed is not None:
            require(self.cow_speed >= 0, f"{prefix}.cow_speed", self.cow_speed, ">= 0 m/s or null")
        if self.solver not in SHIELD_SOLVERS:
            raise ConfigError(
                f"{prefix}.solver={self.solver!r} is unknown: allowed {', '.join(SHIELD_SOLVERS)}"
            )
        require_at_least(self, prefix, 4, "polygon_sides")
        require_non_negative(self, prefix, tolerance="m/s")

    def check_drones(self, drone: DroneConfig, prefix: str = "shield") -> None:
        """Refuse a braking budget the drones cannot fly (``env.drone.max_acceleration``)."""
        require(
            self.braking_acceleration <= drone.max_acceleration,
            f"{prefix}.braking_acceleration",
            self.braking_acceleration,
            f"<= env.drone.max_acceleration ({drone.max_acceleration} m/s^2)",
        )


# Tasks (``task=<name>``, conf/task/): encirclement (the paper's) or driving the herd to a goal paddock.
TASKS: tuple[str, ...] = ("encircle", "drive")
# Where the goal paddock lies from the herd's spawn centre (``env.goal.bearing``).
GOAL_BEARINGS: tuple[str, ...] = ("away", "random")


@dataclass(frozen=True)
@conf_defaults("env.goal")
class GoalConfig:
    """The drive task's goal paddock (issue 16; ``conf/task/drive.yaml``): a circle of ``radius`` whose
    centre lies ``distance`` from the herd's spawn centre. ``bearing: away`` puts it on the ray from the
    origin (the drones' spawn area) through the herd's centre, beyond the herd, so the drones start on the
    herd's far side from the goal; ``random`` draws the bearing per scenario. Off (``task=encircle``): no
    goal, nothing of it is computed."""

    task: str  # encircle | drive (TASKS)
    distance: float  # m, herd spawn centre to the paddock's centre
    radius: float  # m, the paddock's radius
    bearing: str  # away | random (GOAL_BEARINGS)

    @property
    def enabled(self) -> bool:
        """Whether the world has a goal paddock (``task=drive``)."""
        return self.task == "drive"

    def validate(self, prefix: str) -> None:
        if self.task not in TASKS:
            raise ConfigError(f"{prefix}.task={self.task!r} is unknown: allowed {', '.join(TASKS)}")
        if self.bearing not in GOAL_BEARINGS:
            raise ConfigError(
                f"{prefix}.bearing={self.bearing!r} is unknown: allowed {', '.join(GOAL_BEARINGS)}"
            )
        require_non_negative(self, prefix, distance="m")
        require_positive(self, prefix, radius="m")


@dataclass(frozen=True)
@conf_defaults("env")
class EnvConfig:
    """The simulated world: backend, timing, cattle, drones and spawn distribution."""

    backend: str
    control_hz: float
    physics_hz: float
    cattle: CattleConfig
    drone: DroneConfig
    pybullet: PybulletConfig
    scenario: ScenarioConfig
    goal: GoalConfig  # the drive task's paddock (task=drive)

    @property
    def dt(self) -> float:
        """Control period in seconds."""
        return 1.0 / self.control_hz

    @property
    def physics_substeps(self) -> int:
        """Physics steps per control period (``physics_hz / control_hz``, checked whole by ``validate``)."""
        return max(1, round(self.physics_hz / self.control_hz))

    def validate(self, prefix: str = "env") -> None:
        if self.backend not in BACKENDS:
            raise ConfigError(f"{prefix}.backend={self.backend!r} is unknown: allowed {', '.join(BACKENDS)}")
        require(0 < self.control_hz <= 1000, f"{prefix}.control_hz", self.control_hz, "(0, 1000] Hz")
        require(0 < self.physics_hz <= 10000, f"{prefix}.physics_hz", self.physics_hz, "(0, 10000] Hz")
        self.cattle.validate(f"{prefix}.cattle")
        self.drone.validate(f"{prefix}.drone")
        self.pybullet.validate(f"{prefix}.pybullet")
        if self.backend == "pybullet":
            # Commands and rotor speeds are held over whole physics steps; a fractional ratio of the rates
            # would make the loops drift against the physics clock.
            require(
                _is_whole_multiple(self.physics_hz, self.control_hz),
                f"{prefix}.physics_hz",
                self.physics_hz,
                f"a whole multiple of {prefix}.control_hz ({self.control_hz:g} Hz), "
                f"e.g. {self.control_hz * max(1, round(self.physics_hz / self.control_hz)):g} Hz",
            )
            attitude_hz = self.pybullet.attitude_hz
            require(
                _is_whole_multiple(self.physics_hz, attitude_hz)
                and _is_whole_multiple(attitude_hz, self.control_hz),
                f"{prefix}.pybullet.attitude_hz",
                attitude_hz,
                f"a whole multiple of {prefix}.control_hz ({self.control_hz:g} Hz) that divides "
                f"{prefix}.physics_hz ({self.physics_hz:g} Hz)",
            )
        self.scenario.validate(f"{prefix}.scenario")
        self.goal.validate(f"{prefix}.goal")


# The drone count is drawn per episode in [min, max]; fewer than 3 drones cannot enclose a herd, and the
# observation's fixed-size arrays need an upper bound.
MIN_DRONES = 3
MAX_DRONES = 64


@dataclass(frozen=True)
@conf_defaults("drones")
class DronesConfig:
    """How many drones fly an episode: drawn uniformly from [min, max] at every reset (paper: 4 to 12)."""

    min: int
    max: int

    def validate(self, prefix: str = "drones") -> None:
        require(
            MIN_DRONES <= self.min <= MAX_DRONES,
            f"{prefix}.min",
            self.min,
            f"an integer in [{MIN_DRONES}, {MAX_DRONES}] (fewer than {MIN_DRONES} drones enclose nothing)",
        )
        require(
            MIN_DRONES <= self.max <= MAX_DRONES,
            f"{prefix}.max",
            self.max,
            f"an integer in [{MIN_DRONES}, {MAX_DRONES}]",
        )
        require(self.min <= self.max, f"{prefix}.min", self.min, f"<= {prefix}.max ({self.max})")


@dataclass(frozen=True)
class WorldConfig:
    """Everything the batched world needs: ``env``, ``drones`` and ``shield`` of the composed config."""

    env: EnvConfig = field(default_factory=EnvConfig)
    drones: DronesConfig = field(default_factory=DronesConfig)
    shield: ShieldConfig = field(default_factory=ShieldConfig)

    def validate(self) -> None:
        self.env.validate("env")
        self.drones.validate("drones")
        self.shield.validate("shield")
        self.shield.check_drones(self.env.drone)


@dataclass(frozen=True)
@conf_defaults()
class RootConfig:
    """The keys of the root config (``conf/config.yaml``) that are not a group's: checked for type and range
    once the config is composed, by every command (:func:`herdctl.config.hydra.compose`)."""

    seed: int

    def validate(self) -> None:
        require(self.seed >= 0, "seed", self.seed, "a non-negative integer")


def world_config(cfg: DictConfig | dict[str, Any]) -> WorldConfig:
    """The validated :class:`WorldConfig` of a composed config (its ``env``, ``drones`` and ``shield``
    groups). A config saved before the ``shield`` group (herdctl 43b66e6 and older) reads as
    :func:`legacy_shield` says; one saved with ``shield.solver=numpy`` (before the compiled loop) as
    ``exact``, the same solutions; one saved without ``env.scenario.spawn_clearance`` with it 0, the spawn
    it was trained and evaluated on."""
    data = to_container(cfg)
    env = dict(data.get("env", {}))
    avoidance = env.pop("avoidance", None)
    scenario = env.get("scenario")
    if isinstance(scenario, Mapping) and "spawn_clearance" not in scenario:
        # Saved before env.scenario.spawn_clearance: no herd was moved clear of the drones then.
        env["scenario"] = {**scenario, "spawn_clearance": 0.0}
    shield = data.get("shield")
    if avoidance is not None and shield is not None:
        raise ConfigError(
            "env.avoidance was replaced by the shield group: allowed shield=off|drones|full (conf/shield/)"
        )
    if isinstance(shield, Mapping) and shield.get("solver") == "numpy":
        # Saved before the compiled shield loop: "numpy" was the same exact enumeration, batched in NumPy.
        shield = {**shield, "solver": "exact"}
    world = WorldConfig(
        env=from_mapping(EnvConfig, env, "env"),
        drones=from_mapping(DronesConfig, data.get("drones", {}), "drones"),
        shield=legacy_shield(avoidance) if shield is None else from_mapping(ShieldConfig, shield, "shield"),
    )
    world.validate()
    return world


def legacy_shield(avoidance: Mapping[str, Any] | None) -> ShieldConfig:
    """The shield of a config saved before the ``shield`` group replaced ``env.avoidance``: ``shield=drones``
    (with its default keys) where ``env.avoidance.enabled`` was true, ``shield=off`` otherwise; the old
    filter's own keys have no successor and are dropped."""
    enabled = bool(avoidance.get("enabled", False)) if isinstance(avoidance, Mapping) else False
    return preset_config(ShieldConfig, "shield", "shield/drones" if enabled else "shield/off")
