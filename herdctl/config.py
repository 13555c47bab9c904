"""Typed configuration schemas.

YAML under ``conf/`` holds the values; these dataclasses hold the schema: types, defaults and allowed ranges.
:func:`from_mapping` turns a (Hydra-composed) mapping into a frozen dataclass and rejects unknown keys and
wrong types, naming the key; each ``validate`` rejects values out of range. The core of herdctl takes these
dataclasses, so it can be used from plain Python without Hydra.
"""

from __future__ import annotations

import dataclasses
import math
import types
import typing
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, TypeVar

from herdctl.errors import ConfigError

T = TypeVar("T")

# Drone backends that can be selected with ``env.backend``.
BACKENDS: tuple[str, ...] = ("kinematic", "pybullet")
# How drones are placed at an episode's start (``env.scenario.drone_spawn``, herdctl.world.scenario).
DRONE_SPAWNS: tuple[str, ...] = ("box", "grid")


def require(ok: bool, key: str, value: Any, allowed: str) -> None:
    """Raise a :class:`ConfigError` naming ``key``, its ``value`` and what is ``allowed`` unless ``ok``."""
    if not ok:
        raise ConfigError(f"{key}={value!r} is out of range: allowed {allowed}")


# Frames of the group objective's target: the world's coordinates, or an offset from the herd's spawn centre.
GROUP_FRAMES: tuple[str, ...] = ("world", "herd")


@dataclass(frozen=True)
class GroupObjectiveConfig:
    """Olfati-Saber's gamma agent (the authors' ``_global_clustering``): every cow is drawn towards a
    consensus point, ``-c1g sigma_1(q_i - q_r) - c2g p_i``. The point starts at ``target`` (in the world's
    frame, or from the herd's spawn centre) and may drift: at ``drift_speed`` along a heading drawn per
    scenario that turns as a random walk of ``drift_turn_sd`` rad per sqrt(s)."""

    enabled: bool = False
    target: tuple[float, float] = (0.0, 0.0)  # m, in ``frame``
    frame: str = "world"  # world | herd
    position_gain: float = 5.0  # c1g, m/s^2 (authors' code)
    velocity_gain: float = 0.2 * math.sqrt(5.0)  # c2g = 0.2 sqrt(c1g), 1/s (authors' code)
    drift_speed: float = 0.0  # m/s, speed of the consensus point
    drift_turn_sd: float = 0.0  # rad/sqrt(s), heading random walk of the consensus point

    def validate(self, prefix: str) -> None:
        if self.frame not in GROUP_FRAMES:
            raise ConfigError(f"{prefix}.frame={self.frame!r} is unknown: allowed {', '.join(GROUP_FRAMES)}")
        require(self.position_gain >= 0, f"{prefix}.position_gain", self.position_gain, ">= 0")
        require(self.velocity_gain >= 0, f"{prefix}.velocity_gain", self.velocity_gain, ">= 0")
        require(self.drift_speed >= 0, f"{prefix}.drift_speed", self.drift_speed, ">= 0 m/s")
        require(self.drift_turn_sd >= 0, f"{prefix}.drift_turn_sd", self.drift_turn_sd, ">= 0 rad/sqrt(s)")


@dataclass(frozen=True)
class GrazingConfig:
    """Grazing noise: a Langevin (Ornstein-Uhlenbeck velocity) term on every cow,
    ``dv = -v / tau dt + speed_sd sqrt(2 / tau) dW``, so that alone a cow's velocity has the standard
    deviation ``speed_sd`` per axis and forgets itself over ``correlation_time``. Off at ``speed_sd = 0``."""

    speed_sd: float = 0.0  # m/s, per axis
    correlation_time: float = 5.0  # s, tau

    @property
    def enabled(self) -> bool:
        return self.speed_sd > 0

    def validate(self, prefix: str) -> None:
        require(self.speed_sd >= 0, f"{prefix}.speed_sd", self.speed_sd, ">= 0 m/s")
        require(self.correlation_time > 0, f"{prefix}.correlation_time", self.correlation_time, "> 0 s")


@dataclass(frozen=True)
class PanicConfig:
    """A flight response that rises sharply when a drone comes near: the top speed ``v_f(d) = max_speed +
    (flight_speed - max_speed) s(d)``, ``s(d) = 1 / (1 + exp((d - radius) / sharpness))`` of the nearest
    flying drone's distance ``d``, and a pull towards fleeing at ``v_f(d)`` straight away from it, of time
    constant ``response_time`` and weight ``s(d)`` (:class:`herdctl.world.cattle.Herd`)."""

    enabled: bool = False
    flight_speed: float = 1.0  # m/s, the top speed with a drone on top of the cow
    radius: float = 0.8  # m, the top speed is halfway to flight_speed at this distance
    sharpness: float = 0.1  # m, width of the rise
    response_time: float = 0.2  # s, time constant of the flight away from the drone (0: top speed only)

    def validate(self, prefix: str, max_speed: float) -> None:
        require(
            self.flight_speed >= max_speed,
            f"{prefix}.flight_speed",
            self.flight_speed,
            f">= the calm top speed max_speed ({max_speed} m/s)",
        )
        require(self.radius > 0, f"{prefix}.radius", self.radius, "> 0 m")
        require(self.sharpness > 0, f"{prefix}.sharpness", self.sharpness, "> 0 m")
        require(self.response_time >= 0, f"{prefix}.response_time", self.response_time, ">= 0 s")


@dataclass(frozen=True)
class LaggardsConfig:
    """A share of the herd, drawn per scenario, that reacts late to drones: their push from the drones is
    the true push ``delay`` seconds ago (a dead time), passed through a first-order lag of time constant
    ``reaction_time``."""

    fraction: float = 0.0  # [-] share of the cows; round(fraction * count) of them
    reaction_time: float = 2.0  # s
    delay: float = 0.0  # s, dead time before a laggard feels a drone at all

    def validate(self, prefix: str) -> None:
        require(0 <= self.fraction <= 1, f"{prefix}.fraction", self.fraction, "[0, 1]")
        require(self.reaction_time > 0, f"{prefix}.reaction_time", self.reaction_time, "> 0 s")
        require(self.delay >= 0, f"{prefix}.delay", self.delay, ">= 0 s")


@dataclass(frozen=True)
class CattleConfig:
    """Olfati-Saber alpha-lattice flocking (paper eq. 1) plus repulsion from drones, and the optional terms
    of the presets in ``conf/env/cattle/``: group objective, grazing noise, panic, laggards."""

    name: str = "still"  # the preset this config came from (a label for results)
    count: int = 16
    max_speed: float = 0.2  # m/s
    lattice_distance: float = 1.0  # d, m
    interaction_range: float = 1.2  # r, m
    sigma_epsilon: float = 0.1  # eps of the sigma-norm
    phi_a: float = 5.0
    phi_b: float = 5.0
    bump_h: float = 0.2
    gradient_gain: float = 3.0  # c1a
    consensus_gain: float = 2.0 * math.sqrt(3.0)  # c2a = 2 sqrt(c1a)
    acceleration_scale: float = 1.0  # [-] multiplies the flocking law's acceleration
    drone_repulsion_radius: float = 1.1  # m
    drone_repulsion_gain: float = 2.0  # m^(1+power)/s^2
    drone_repulsion_power: float = 1.0  # [-] 1: inverse distance, 2: inverse square
    drone_repulsion_softening: float = 0.1  # m
    dense_max_cows: int = 64
    group_objective: GroupObjectiveConfig = field(default_factory=GroupObjectiveConfig)
    grazing: GrazingConfig = field(default_factory=GrazingConfig)
    panic: PanicConfig = field(default_factory=PanicConfig)
    laggards: LaggardsConfig = field(default_factory=LaggardsConfig)

    @property
    def stochastic(self) -> bool:
        """True when a term draws random numbers (per world, from its scenario)."""
        go = self.group_objective
        drifting = go.enabled and go.drift_speed > 0  # along a heading drawn per scenario
        return self.grazing.enabled or drifting or self.laggards.fraction > 0

    def validate(self, prefix: str) -> None:
        require(self.count >= 1, f"{prefix}.count", self.count, "an integer >= 1")
        require(self.max_speed > 0, f"{prefix}.max_speed", self.max_speed, "> 0 m/s")
        require(self.lattice_distance > 0, f"{prefix}.lattice_distance", self.lattice_distance, "> 0 m")
        require(
            self.interaction_range >= self.lattice_distance,
            f"{prefix}.interaction_range",
            self.interaction_range,
            f">= lattice_distance ({self.lattice_distance} m; equal: a lattice that only repels)",
        )
        require(self.sigma_epsilon > 0, f"{prefix}.sigma_epsilon", self.sigma_epsilon, "> 0")
        require(
            0 < self.phi_a <= self.phi_b, f"{prefix}.phi_a", self.phi_a, f"0 < phi_a <= phi_b ({self.phi_b})"
        )
        require(0 <= self.bump_h < 1, f"{prefix}.bump_h", self.bump_h, "[0, 1)")
        require(self.gradient_gain >= 0, f"{prefix}.gradient_gain", self.gradient_gain, ">= 0")
        require(self.consensus_gain >= 0, f"{prefix}.consensus_gain", self.consensus_gain, ">= 0")
        require(self.acceleration_scale > 0, f"{prefix}.acceleration_scale", self.acceleration_scale, "> 0")
        require(
            self.drone_repulsion_radius > 0,
            f"{prefix}.drone_repulsion_radius",
            self.drone_repulsion_radius,
            "> 0 m",
        )
        require(
            self.drone_repulsion_gain >= 0,
            f"{prefix}.drone_repulsion_gain",
            self.drone_repulsion_gain,
            ">= 0",
        )
        require(
            self.drone_repulsion_power > 0,
            f"{prefix}.drone_repulsion_power",
            self.drone_repulsion_power,
            "> 0 (1: inverse distance, 2: inverse square)",
        )
        require(
            self.drone_repulsion_softening > 0,
            f"{prefix}.drone_repulsion_softening",
            self.drone_repulsion_softening,
            "> 0 m",
        )
        require(self.dense_max_cows >= 1, f"{prefix}.dense_max_cows", self.dense_max_cows, ">= 1")
        self.group_objective.validate(f"{prefix}.group_objective")
        self.grazing.validate(f"{prefix}.grazing")
        self.panic.validate(f"{prefix}.panic", self.max_speed)
        self.laggards.validate(f"{prefix}.laggards")


@dataclass(frozen=True)
class DroneConfig:
    """Drone flight limits and the kinematic backend's response."""

    max_speed: float = 2.5  # m/s (0.3 x 30 km/h)
    altitude: float = 0.45  # m
    # Fitted to the pybullet backend's closed loop (default env.pybullet) by
    # herdctl.world.pybullet_drones.fit_kinematic_response (`python -m herdctl.world.pybullet_drones`), so a
    # policy trained on the kinematic backend meets the same response on pybullet. Refit after changing
    # the pybullet gains or tilt limit.
    time_constant: float = 0.274  # s, first-order velocity response (fitted)
    max_acceleration: float = 2.87  # m/s^2, horizontal (fitted)

    def validate(self, prefix: str) -> None:
        require(self.max_speed > 0, f"{prefix}.max_speed", self.max_speed, "> 0 m/s")
        require(self.altitude > 0, f"{prefix}.altitude", self.altitude, "> 0 m")
        require(self.time_constant > 0, f"{prefix}.time_constant", self.time_constant, "> 0 s")
        require(self.max_acceleration > 0, f"{prefix}.max_acceleration", self.max_acceleration, "> 0 m/s^2")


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
class PybulletConfig:
    """The pybullet quadrotor backend: Crazyflie 2.x motors and its cascaded PID (FACTS section 3).

    Velocity command -> thrust vector (velocity loop in x, y; altitude loop in z) -> attitude loop -> motor
    PWM -> rpm. In velocity mode the horizontal position setpoint is the drone's own position (as in the
    authors' velocity-controlled environment), so FACTS' x/y force P and I gains have no role and are not
    keys; the z ones hold the altitude. Vectors are per body axis (x, y, z).
    """

    gui: bool = False  # world 0 in pybullet's GUI (needs a display); the other worlds stay DIRECT
    attitude_hz: float = 120.0  # Hz, attitude loop rate: divides physics_hz, a multiple of control_hz
    velocity_gain: tuple[float, float, float] = (0.2, 0.2, 0.5)  # N/(m/s), FACTS force D
    altitude_gain: float = 1.25  # N/m, FACTS force P (z)
    altitude_integral_gain: float = 0.05  # N/(m s), FACTS force I (z)
    altitude_integral_limit: float = 0.15  # m s, anti-windup bound of the altitude error integral
    max_tilt: float = 20.0  # deg, thrust leans at most this far (Crazyflie firmware rLimit, pLimit)
    attitude_gain: tuple[float, float, float] = (7e4, 7e4, 6e4)  # PWM/rad, FACTS torque P
    attitude_integral_gain: tuple[float, float, float] = (0.0, 0.0, 500.0)  # PWM/(rad s), FACTS torque I
    attitude_rate_gain: tuple[float, float, float] = (2e4, 2e4, 1.2e4)  # PWM/(rad/s), FACTS torque D
    attitude_integral_limit: tuple[float, float, float] = (1.0, 1.0, 1500.0)  # rad s, anti-windup
    max_torque_pwm: float = 3200.0  # PWM, bound of each axis' torque command before mixing
    thrust_coefficient: float = 3.16e-10  # kf, N/rpm^2 (FACTS)
    torque_coefficient: float = 7.94e-12  # km, N m/rpm^2 (FACTS)
    pwm_to_rpm_scale: float = 0.2685  # rpm per PWM unit (FACTS)
    pwm_to_rpm_offset: float = 4070.3  # rpm at PWM 0 (FACTS)
    pwm_min: float = 20000.0  # PWM (FACTS)
    pwm_max: float = 65535.0  # PWM (FACTS)

    def validate(self, prefix: str) -> None:
        require(0 < self.attitude_hz <= 10000, f"{prefix}.attitude_hz", self.attitude_hz, "(0, 10000] Hz")
        _require_vector(self.velocity_gain, f"{prefix}.velocity_gain", "> 0", lambda v: v > 0)
        require(self.altitude_gain > 0, f"{prefix}.altitude_gain", self.altitude_gain, "> 0 N/m")
        require(
            self.altitude_integral_gain >= 0,
            f"{prefix}.altitude_integral_gain",
            self.altitude_integral_gain,
            ">= 0 N/(m s)",
        )
        require(
            self.altitude_integral_limit >= 0,
            f"{prefix}.altitude_integral_limit",
            self.altitude_integral_limit,
            ">= 0 m s",
        )
        require(0 < self.max_tilt < 90, f"{prefix}.max_tilt", self.max_tilt, "(0, 90) deg")
        _require_vector(self.attitude_gain, f"{prefix}.attitude_gain", "> 0", lambda v: v > 0)
        _require_vector(
            self.attitude_integral_gain, f"{prefix}.attitude_integral_gain", ">= 0", lambda v: v >= 0
        )
        _require_vector(self.attitude_rate_gain, f"{prefix}.attitude_rate_gain", ">= 0", lambda v: v >= 0)
        _require_vector(
            self.attitude_integral_limit, f"{prefix}.attitude_integral_limit", ">= 0", lambda v: v >= 0
        )
        require(self.max_torque_pwm > 0, f"{prefix}.max_torque_pwm", self.max_torque_pwm, "> 0 PWM")
        require(
            self.thrust_coefficient > 0,
            f"{prefix}.thrust_coefficient",
            self.thrust_coefficient,
            "> 0 N/rpm^2",
        )
        require(
            self.torque_coefficient > 0,
            f"{prefix}.torque_coefficient",
            self.torque_coefficient,
            "> 0 N m/rpm^2",
        )
        require(self.pwm_to_rpm_scale > 0, f"{prefix}.pwm_to_rpm_scale", self.pwm_to_rpm_scale, "> 0")
        require(self.pwm_min >= 0, f"{prefix}.pwm_min", self.pwm_min, ">= 0 PWM")
        require(self.pwm_max > self.pwm_min, f"{prefix}.pwm_max", self.pwm_max, f"> pwm_min ({self.pwm_min})")
        require(
            self.pwm_to_rpm_scale * self.pwm_min + self.pwm_to_rpm_offset >= 0,
            f"{prefix}.pwm_to_rpm_offset",
            self.pwm_to_rpm_offset,
            f"an offset that keeps the rpm at pwm_min ({self.pwm_min}) >= 0",
        )


@dataclass(frozen=True)
class ScenarioConfig:
    """Spawn distribution of an episode (FACTS section 2)."""

    herd_distance_min: float = 8.0  # m, herd centre from the origin
    herd_distance_max: float = 13.0  # m
    herd_half_width: float = 2.0  # m, cows within +- this of the herd centre, per axis
    cow_min_separation: float = 0.8  # m
    drone_spawn: str = "box"  # box: random in a square at the origin; grid: the authors' rows (DRONE_SPAWNS)
    drone_spawn_half_width: float = 1.5  # m, box: drones within +- this of the origin, per axis
    drone_min_separation: float = 0.5  # m, box: minimum spawn distance between drones
    drone_grid_spacing: float = 1.75  # m, grid: distance between neighbours in a row and between the rows

    def validate(self, prefix: str) -> None:
        require(self.herd_distance_min >= 0, f"{prefix}.herd_distance_min", self.herd_distance_min, ">= 0 m")
        require(
            self.herd_distance_max >= self.herd_distance_min,
            f"{prefix}.herd_distance_max",
            self.herd_distance_max,
            f">= herd_distance_min ({self.herd_distance_min} m)",
        )
        require(self.herd_half_width > 0, f"{prefix}.herd_half_width", self.herd_half_width, "> 0 m")
        require(
            self.cow_min_separation >= 0, f"{prefix}.cow_min_separation", self.cow_min_separation, ">= 0 m"
        )
        require(
            self.drone_spawn_half_width > 0,
            f"{prefix}.drone_spawn_half_width",
            self.drone_spawn_half_width,
            "> 0 m",
        )
        require(
            self.drone_min_separation >= 0,
            f"{prefix}.drone_min_separation",
            self.drone_min_separation,
            ">= 0 m",
        )
        if self.drone_spawn not in DRONE_SPAWNS:
            raise ConfigError(
                f"{prefix}.drone_spawn={self.drone_spawn!r} is unknown: allowed {', '.join(DRONE_SPAWNS)}"
            )
        require(self.drone_grid_spacing > 0, f"{prefix}.drone_grid_spacing", self.drone_grid_spacing, "> 0 m")


# The shield's solvers (``shield.solver``): exact enumeration in NumPy, or DAQP one problem at a time.
SHIELD_SOLVERS: tuple[str, ...] = ("numpy", "daqp")


@dataclass(frozen=True)
class ShieldConfig:
    """The safety shield on every controller's velocity commands (``conf/shield/``; herdctl, the paper names
    such a layer as future work). :mod:`herdctl.world.shield` has the barriers and the QP.

    Each flying drone's command is changed as little as possible (a QP over the planar command) so that
    braking-distance barriers hold to every drone (``drones``) and every cow (``cattle``) within its
    ``sensing_range``, inside its speed and acceleration bounds. The defaults are the paper's world: no
    barrier at all (``shield=off``).
    """

    drones: bool = False  # barriers between drones
    cattle: bool = False  # barriers between drones and cows
    drone_distance: float = 0.5  # m, minimum drone-drone distance (> the 0.2 m collision)
    cow_distance: float = 0.5  # m, minimum drone-cow distance (eval.min_cow_distance)
    margin: float = 0.1  # m, added to both distances inside the barriers (the 60 Hz hold, pybullet's lag)
    braking_acceleration: float = 1.0  # m/s^2, deceleration each drone budgets for (<= its max_acceleration)
    decay_rate: float = 2.0  # 1/s, alpha of h_dot >= -alpha h
    sensing_range: float = 4.0  # m, drones and cows within this get a barrier each; farther ones none
    cow_speed: float | None = None  # m/s, a cow is taken to come straight at the drone this fast; None: top
    solver: str = "numpy"  # numpy: exact enumeration, batched; daqp: one C call per problem
    polygon_sides: int = 32  # daqp only: the speed and acceleration discs as inscribed polygons
    tolerance: float = 1.0e-9  # m/s, a command that meets every barrier within this passes unchanged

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
        require(self.drone_distance > 0, f"{prefix}.drone_distance", self.drone_distance, "> 0 m")
        require(self.cow_distance > 0, f"{prefix}.cow_distance", self.cow_distance, "> 0 m")
        require(self.margin >= 0, f"{prefix}.margin", self.margin, ">= 0 m")
        require(
            self.braking_acceleration > 0,
            f"{prefix}.braking_acceleration",
            self.braking_acceleration,
            "> 0 m/s^2",
        )
        require(self.decay_rate > 0, f"{prefix}.decay_rate", self.decay_rate, "> 0 1/s")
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
        require(self.polygon_sides >= 4, f"{prefix}.polygon_sides", self.polygon_sides, "an integer >= 4")
        require(self.tolerance >= 0, f"{prefix}.tolerance", self.tolerance, ">= 0 m/s")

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
class GoalConfig:
    """The drive task's goal paddock (issue 16; ``conf/task/drive.yaml``): a circle of ``radius`` whose
    centre lies ``distance`` from the herd's spawn centre. ``bearing: away`` puts it on the ray from the
    origin (the drones' spawn area) through the herd's centre, beyond the herd, so the drones start on the
    herd's far side from the goal; ``random`` draws the bearing per scenario. Off (``task=encircle``): no
    goal, nothing of it is computed."""

    task: str = "encircle"  # encircle | drive (TASKS)
    distance: float = 15.0  # m, herd spawn centre to the paddock's centre
    radius: float = 4.0  # m, the paddock's radius
    bearing: str = "away"  # away | random (GOAL_BEARINGS)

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
        require(self.distance >= 0, f"{prefix}.distance", self.distance, ">= 0 m")
        require(self.radius > 0, f"{prefix}.radius", self.radius, "> 0 m")


@dataclass(frozen=True)
class EnvConfig:
    """The simulated world: backend, timing, cattle, drones and spawn distribution."""

    backend: str = "kinematic"
    control_hz: float = 60.0  # Hz
    physics_hz: float = 240.0  # Hz, rigid-body step of the pybullet backend; a whole multiple of control_hz
    cattle: CattleConfig = field(default_factory=CattleConfig)
    drone: DroneConfig = field(default_factory=DroneConfig)
    pybullet: PybulletConfig = field(default_factory=PybulletConfig)
    scenario: ScenarioConfig = field(default_factory=ScenarioConfig)
    goal: GoalConfig = field(default_factory=GoalConfig)  # the drive task's paddock (task=drive)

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
class DronesConfig:
    """How many drones fly an episode: drawn uniformly from [min, max] at every reset (paper: 4 to 12)."""

    min: int = 4
    max: int = 12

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
class RootConfig:
    """The keys of the root config (``conf/config.yaml``) that are not a group's: checked for type and range
    once the config is composed, by every command (:func:`herdctl.configuration.compose`)."""

    seed: int = 0  # experiment seed: scenarios, drone counts and network initialisation derive from it

    def validate(self) -> None:
        require(self.seed >= 0, "seed", self.seed, "a non-negative integer")


def _type_name(tp: Any) -> str:
    return getattr(tp, "__name__", str(tp))


def _kind(value: Any) -> str:
    """What a YAML value is, in the words a type error uses: ``a string``, ``a number``, ..."""
    if value is None:
        return "null"
    if isinstance(value, bool):
        return "a boolean"
    if isinstance(value, int):
        return "an integer"
    if isinstance(value, float):
        return "a decimal number"
    if isinstance(value, str):
        return "a string"
    if isinstance(value, Mapping):
        return "a mapping"
    if hasattr(value, "__iter__"):
        return "a list"
    return f"a {type(value).__name__}"


def type_error(key: str, value: Any, expected: str) -> ConfigError:
    """The :class:`ConfigError` for ``key=value`` of the wrong type: it says so, what type was expected and
    what type was given (a value of the right type outside its range is :func:`require`'s error instead)."""
    return ConfigError(f"{key}={value!r} has the wrong type: expected {expected}, got {_kind(value)}")


def _coerce(value: Any, tp: Any, key: str) -> Any:
    """Check ``value`` against the annotation ``tp`` and convert lists to tuples and ints to floats."""
    origin = typing.get_origin(tp)
    if dataclasses.is_dataclass(tp):
        if not isinstance(value, Mapping):
            raise type_error(key, value, f"a mapping of {_type_name(tp)} keys")
        return from_mapping(tp, value, key)
    if origin in (typing.Union, types.UnionType):
        args = typing.get_args(tp)
        if value is None and type(None) in args:
            return None
        inner = [a for a in args if a is not type(None)]
        return _coerce(value, inner[0], key)
    if origin is tuple:
        args = typing.get_args(tp)
        if isinstance(value, (str, bytes, Mapping)) or not hasattr(value, "__iter__"):
            raise type_error(key, value, "a list")
        items = list(value)
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_coerce(v, args[0], f"{key}[{i}]") for i, v in enumerate(items))
        if len(items) != len(args):
            raise ConfigError(f"{key}: expected a list of {len(args)} values, got {len(items)}: {items!r}")
        return tuple(_coerce(v, a, f"{key}[{i}]") for i, (v, a) in enumerate(zip(items, args, strict=True)))
    if tp is bool:
        if not isinstance(value, bool):
            raise type_error(key, value, "true or false")
        return value
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise type_error(key, value, "an integer")
        return value
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise type_error(key, value, "a number")
        if not math.isfinite(float(value)):
            raise ConfigError(f"{key}={value!r} is out of range: allowed a finite number")
        return float(value)
    if tp is str:
        if not isinstance(value, str):
            raise type_error(key, value, "a string")
        return value
    if tp is Any:
        return value
    raise TypeError(f"unsupported annotation {tp!r} for {key}")


def from_mapping(cls: type[T], data: Mapping[str, Any], prefix: str = "") -> T:
    """Build the dataclass ``cls`` from ``data``, rejecting unknown keys and wrong types by name.

    Keys missing from ``data`` take the dataclass defaults. Range checks are left to ``validate``.
    """
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)}  # type: ignore[arg-type]
    unknown = sorted(set(data) - set(fields))
    if unknown:
        where = f"{prefix}." if prefix else ""
        raise ConfigError(f"unknown key {where}{unknown[0]}: allowed keys are {', '.join(sorted(fields))}")
    kwargs = {
        name: _coerce(data[name], hints[name], f"{prefix}.{name}" if prefix else name)
        for name in fields
        if name in data
    }
    return cls(**kwargs)


def to_dict(obj: Any) -> dict[str, Any]:
    """A plain-YAML-friendly dict of a config dataclass (tuples become lists)."""

    def convert(v: Any) -> Any:
        if isinstance(v, tuple):
            return [convert(x) for x in v]
        if isinstance(v, dict):
            return {k: convert(x) for k, x in v.items()}
        return v

    return convert(dataclasses.asdict(obj))
