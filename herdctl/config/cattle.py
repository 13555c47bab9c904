"""The herd's schemas (``env.cattle``, the presets of ``conf/env/cattle/``): Olfati-Saber flocking (paper
eq. 1), repulsion from drones, and the optional group objective, grazing noise, panic and laggards."""

from __future__ import annotations

from dataclasses import dataclass

from herdctl.config.defaults import conf_defaults
from herdctl.config.mapping import require, require_at_least, require_non_negative, require_positive
from herdctl.errors import ConfigError

# Frames of the group objective's target: the world's coordinates, or an offset from the herd's spawn centre.
GROUP_FRAMES: tuple[str, ...] = ("world", "herd")


@dataclass(frozen=True)
@conf_defaults("env.cattle.group_objective")
class GroupObjectiveConfig:
    """Olfati-Saber's gamma agent (the authors' ``_global_clustering``): every cow is drawn towards a
    consensus point, ``-c1g sigma_1(q_i - q_r) - c2g p_i``. The point starts at ``target`` (in the world's
    frame, or from the herd's spawn centre) and may drift: at ``drift_speed`` along a heading drawn per
    scenario that turns as a random walk of ``drift_turn_sd`` rad per sqrt(s)."""

    enabled: bool
    target: tuple[float, float]
    frame: str
    position_gain: float
    velocity_gain: float
    drift_speed: float
    drift_turn_sd: float

    def validate(self, prefix: str) -> None:
        if self.frame not in GROUP_FRAMES:
            raise ConfigError(f"{prefix}.frame={self.frame!r} is unknown: allowed {', '.join(GROUP_FRAMES)}")
        require_non_negative(self, prefix, position_gain="", velocity_gain="", drift_speed="m/s")
        require_non_negative(self, prefix, drift_turn_sd="rad/sqrt(s)")


@dataclass(frozen=True)
@conf_defaults("env.cattle.grazing")
class GrazingConfig:
    """Grazing noise: a Langevin (Ornstein-Uhlenbeck velocity) term on every cow,
    ``dv = -v / tau dt + speed_sd sqrt(2 / tau) dW``, so that alone a cow's velocity has the standard
    deviation ``speed_sd`` per axis and forgets itself over ``correlation_time``. Off at ``speed_sd = 0``."""

    speed_sd: float
    correlation_time: float

    @property
    def enabled(self) -> bool:
        return self.speed_sd > 0

    def validate(self, prefix: str) -> None:
        require_non_negative(self, prefix, speed_sd="m/s")
        require_positive(self, prefix, correlation_time="s")


@dataclass(frozen=True)
@conf_defaults("env.cattle.panic")
class PanicConfig:
    """A flight response that rises sharply when a drone comes near: the top speed ``v_f(d) = max_speed +
    (flight_speed - max_speed) s(d)``, ``s(d) = 1 / (1 + exp((d - radius) / sharpness))`` of the nearest
    flying drone's distance ``d``, and a pull towards fleeing at ``v_f(d)`` straight away from it, of time
    constant ``response_time`` and weight ``s(d)`` (:class:`herdctl.world.cattle.Herd`)."""

    enabled: bool
    flight_speed: float
    radius: float
    sharpness: float
    response_time: float  # s, time constant of the flight away from the drone (0: top speed only)

    def validate(self, prefix: str, max_speed: float) -> None:
        require(
            self.flight_speed >= max_speed,
            f"{prefix}.flight_speed",
            self.flight_speed,
            f">= the calm top speed max_speed ({max_speed} m/s)",
        )
        require_positive(self, prefix, radius="m", sharpness="m")
        require_non_negative(self, prefix, response_time="s")


@dataclass(frozen=True)
@conf_defaults("env.cattle.laggards")
class LaggardsConfig:
    """A share of the herd, drawn per scenario, that reacts late to drones: their push from the drones is
    the true push ``delay`` seconds ago (a dead time), passed through a first-order lag of time constant
    ``reaction_time``."""

    fraction: float
    reaction_time: float
    delay: float  # s, dead time before a laggard feels a drone at all

    def validate(self, prefix: str) -> None:
        require(0 <= self.fraction <= 1, f"{prefix}.fraction", self.fraction, "[0, 1]")
        require_positive(self, prefix, reaction_time="s")
        require_non_negative(self, prefix, delay="s")


@dataclass(frozen=True)
@conf_defaults("env.cattle")
class CattleConfig:
    """Olfati-Saber alpha-lattice flocking (paper eq. 1) plus repulsion from drones, and the optional terms
    of the presets in ``conf/env/cattle/``: group objective, grazing noise, panic, laggards."""

    name: str
    count: int
    max_speed: float
    lattice_distance: float
    interaction_range: float
    sigma_epsilon: float
    phi_a: float
    phi_b: float
    bump_h: float
    gradient_gain: float
    consensus_gain: float
    acceleration_scale: float
    drone_repulsion_radius: float
    drone_repulsion_gain: float
    drone_repulsion_power: float
    drone_repulsion_softening: float
    dense_max_cows: int
    group_objective: GroupObjectiveConfig
    grazing: GrazingConfig
    panic: PanicConfig
    laggards: LaggardsConfig

    @property
    def stochastic(self) -> bool:
        """True when a term draws random numbers (per world, from its scenario)."""
        go = self.group_objective
        drifting = go.enabled and go.drift_speed > 0  # along a heading drawn per scenario
        return self.grazing.enabled or drifting or self.laggards.fraction > 0

    def validate(self, prefix: str) -> None:
        require_at_least(self, prefix, 1, "count")
        require_positive(self, prefix, max_speed="m/s", lattice_distance="m")
        require(
            self.interaction_range >= self.lattice_distance,
            f"{prefix}.interaction_range",
            self.interaction_range,
            f">= lattice_distance ({self.lattice_distance} m; equal: a lattice that only repels)",
        )
        require_positive(self, prefix, sigma_epsilon="")
        require(
            0 < self.phi_a <= self.phi_b, f"{prefix}.phi_a", self.phi_a, f"0 < phi_a <= phi_b ({self.phi_b})"
        )
        require(0 <= self.bump_h < 1, f"{prefix}.bump_h", self.bump_h, "[0, 1)")
        require_non_negative(self, prefix, gradient_gain="", consensus_gain="")
        require_positive(self, prefix, acceleration_scale="", drone_repulsion_radius="m")
        require_non_negative(self, prefix, drone_repulsion_gain="")
        require(
            self.drone_repulsion_power > 0,
            f"{prefix}.drone_repulsion_power",
            self.drone_repulsion_power,
            "> 0 (1: inverse distance, 2: inverse square)",
        )
        require_positive(self, prefix, drone_repulsion_softening="m")
        require(self.dense_max_cows >= 1, f"{prefix}.dense_max_cows", self.dense_max_cows, ">= 1")
        self.group_objective.validate(f"{prefix}.group_objective")
        self.grazing.validate(f"{prefix}.grazing")
        self.panic.validate(f"{prefix}.panic", self.max_speed)
        self.laggards.validate(f"{prefix}.laggards")
