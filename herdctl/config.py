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
BACKENDS: tuple[str, ...] = ("kinematic",)


def _require(ok: bool, key: str, value: Any, allowed: str) -> None:
    if not ok:
        raise ConfigError(f"{key}={value!r} is out of range: allowed {allowed}")


@dataclass(frozen=True)
class GroupObjectiveConfig:
    """Olfati-Saber's optional gamma agent: a static point that the herd is drawn towards."""

    enabled: bool = False
    target: tuple[float, float] = (0.0, 0.0)  # m, world frame
    position_gain: float = 5.0  # c1g, 1/s^2 (authors' code)
    velocity_gain: float = 0.2 * math.sqrt(5.0)  # c2g = 0.2 sqrt(c1g), 1/s (authors' code)

    def validate(self, prefix: str) -> None:
        _require(self.position_gain >= 0, f"{prefix}.position_gain", self.position_gain, ">= 0")
        _require(self.velocity_gain >= 0, f"{prefix}.velocity_gain", self.velocity_gain, ">= 0")


@dataclass(frozen=True)
class CattleConfig:
    """Olfati-Saber alpha-lattice flocking (paper eq. 1, FACTS section 1) plus repulsion from drones."""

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
    drone_repulsion_radius: float = 1.1  # m
    drone_repulsion_gain: float = 2.0  # m^2/s^2
    drone_repulsion_softening: float = 0.1  # m
    dense_max_cows: int = 64
    group_objective: GroupObjectiveConfig = field(default_factory=GroupObjectiveConfig)

    def validate(self, prefix: str) -> None:
        _require(self.count >= 1, f"{prefix}.count", self.count, "an integer >= 1")
        _require(self.max_speed > 0, f"{prefix}.max_speed", self.max_speed, "> 0 m/s")
        _require(self.lattice_distance > 0, f"{prefix}.lattice_distance", self.lattice_distance, "> 0 m")
        _require(
            self.interaction_range > self.lattice_distance,
            f"{prefix}.interaction_range",
            self.interaction_range,
            f"> lattice_distance ({self.lattice_distance} m)",
        )
        _require(self.sigma_epsilon > 0, f"{prefix}.sigma_epsilon", self.sigma_epsilon, "> 0")
        _require(
            0 < self.phi_a <= self.phi_b, f"{prefix}.phi_a", self.phi_a, f"0 < phi_a <= phi_b ({self.phi_b})"
        )
        _require(0 <= self.bump_h < 1, f"{prefix}.bump_h", self.bump_h, "[0, 1)")
        _require(self.gradient_gain >= 0, f"{prefix}.gradient_gain", self.gradient_gain, ">= 0")
        _require(self.consensus_gain >= 0, f"{prefix}.consensus_gain", self.consensus_gain, ">= 0")
        _require(
            self.drone_repulsion_radius > 0,
            f"{prefix}.drone_repulsion_radius",
            self.drone_repulsion_radius,
            "> 0 m",
        )
        _require(
            self.drone_repulsion_gain >= 0,
            f"{prefix}.drone_repulsion_gain",
            self.drone_repulsion_gain,
            ">= 0",
        )
        _require(
            self.drone_repulsion_softening > 0,
            f"{prefix}.drone_repulsion_softening",
            self.drone_repulsion_softening,
            "> 0 m",
        )
        _require(self.dense_max_cows >= 1, f"{prefix}.dense_max_cows", self.dense_max_cows, ">= 1")
        self.group_objective.validate(f"{prefix}.group_objective")


@dataclass(frozen=True)
class DroneConfig:
    """Drone flight limits and the kinematic backend's response."""

    max_speed: float = 2.5  # m/s (0.3 x 30 km/h)
    altitude: float = 0.45  # m
    time_constant: float = 0.3  # s, first-order velocity response
    max_acceleration: float = 5.0  # m/s^2, horizontal

    def validate(self, prefix: str) -> None:
        _require(self.max_speed > 0, f"{prefix}.max_speed", self.max_speed, "> 0 m/s")
        _require(self.altitude > 0, f"{prefix}.altitude", self.altitude, "> 0 m")
        _require(self.time_constant > 0, f"{prefix}.time_constant", self.time_constant, "> 0 s")
        _require(self.max_acceleration > 0, f"{prefix}.max_acceleration", self.max_acceleration, "> 0 m/s^2")


@dataclass(frozen=True)
class ScenarioConfig:
    """Spawn distribution of an episode (FACTS section 2)."""

    herd_distance_min: float = 8.0  # m, herd centre from the origin
    herd_distance_max: float = 13.0  # m
    herd_half_width: float = 2.0  # m, cows within +- this of the herd centre, per axis
    cow_min_separation: float = 0.8  # m
    drone_spawn_half_width: float = 1.5  # m, drones within +- this of the origin, per axis
    drone_min_separation: float = 0.5  # m

    def validate(self, prefix: str) -> None:
        _require(self.herd_distance_min >= 0, f"{prefix}.herd_distance_min", self.herd_distance_min, ">= 0 m")
        _require(
            self.herd_distance_max >= self.herd_distance_min,
            f"{prefix}.herd_distance_max",
            self.herd_distance_max,
            f">= herd_distance_min ({self.herd_distance_min} m)",
        )
        _require(self.herd_half_width > 0, f"{prefix}.herd_half_width", self.herd_half_width, "> 0 m")
        _require(
            self.cow_min_separation >= 0, f"{prefix}.cow_min_separation", self.cow_min_separation, ">= 0 m"
        )
        _require(
            self.drone_spawn_half_width > 0,
            f"{prefix}.drone_spawn_half_width",
            self.drone_spawn_half_width,
            "> 0 m",
        )
        _require(
            self.drone_min_separation >= 0,
            f"{prefix}.drone_min_separation",
            self.drone_min_separation,
            ">= 0 m",
        )


@dataclass(frozen=True)
class EnvConfig:
    """The simulated world: backend, timing, cattle, drones and spawn distribution."""

    backend: str = "kinematic"
    control_hz: float = 60.0  # Hz
    cattle: CattleConfig = field(default_factory=CattleConfig)
    drone: DroneConfig = field(default_factory=DroneConfig)
    scenario: ScenarioConfig = field(default_factory=ScenarioConfig)

    @property
    def dt(self) -> float:
        """Control period in seconds."""
        return 1.0 / self.control_hz

    def validate(self, prefix: str = "env") -> None:
        if self.backend not in BACKENDS:
            raise ConfigError(f"{prefix}.backend={self.backend!r} is unknown: allowed {', '.join(BACKENDS)}")
        _require(0 < self.control_hz <= 1000, f"{prefix}.control_hz", self.control_hz, "(0, 1000] Hz")
        self.cattle.validate(f"{prefix}.cattle")
        self.drone.validate(f"{prefix}.drone")
        self.scenario.validate(f"{prefix}.scenario")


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
        _require(
            MIN_DRONES <= self.min <= MAX_DRONES,
            f"{prefix}.min",
            self.min,
            f"an integer in [{MIN_DRONES}, {MAX_DRONES}] (fewer than {MIN_DRONES} drones enclose nothing)",
        )
        _require(
            MIN_DRONES <= self.max <= MAX_DRONES,
            f"{prefix}.max",
            self.max,
            f"an integer in [{MIN_DRONES}, {MAX_DRONES}]",
        )
        _require(self.min <= self.max, f"{prefix}.min", self.min, f"<= {prefix}.max ({self.max})")


@dataclass(frozen=True)
class WorldConfig:
    """Everything the batched world needs: ``env`` and ``drones`` of the composed config."""

    env: EnvConfig = field(default_factory=EnvConfig)
    drones: DronesConfig = field(default_factory=DronesConfig)

    def validate(self) -> None:
        self.env.validate("env")
        self.drones.validate("drones")


def _type_name(tp: Any) -> str:
    return getattr(tp, "__name__", str(tp))


def _coerce(value: Any, tp: Any, key: str) -> Any:
    """Check ``value`` against the annotation ``tp`` and convert lists to tuples and ints to floats."""
    origin = typing.get_origin(tp)
    if dataclasses.is_dataclass(tp):
        if not isinstance(value, Mapping):
            raise ConfigError(f"{key}: expected a mapping of {_type_name(tp)} keys, got {value!r}")
        return from_mapping(tp, value, key)
    if origin in (typing.Union, types.UnionType):
        args = typing.get_args(tp)
        if value is None and type(None) in args:
            return None
        inner = [a for a in args if a is not type(None)]
        return _coerce(value, inner[0], key)
    if origin is tuple:
        args = typing.get_args(tp)
        if isinstance(value, (str, bytes)) or not hasattr(value, "__iter__"):
            raise ConfigError(f"{key}: expected a list, got {value!r}")
        items = list(value)
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_coerce(v, args[0], f"{key}[{i}]") for i, v in enumerate(items))
        if len(items) != len(args):
            raise ConfigError(f"{key}: expected a list of {len(args)} values, got {len(items)}: {items!r}")
        return tuple(_coerce(v, a, f"{key}[{i}]") for i, (v, a) in enumerate(zip(items, args, strict=True)))
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{key}: expected true or false, got {value!r}")
        return value
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{key}: expected an integer, got {value!r}")
        return value
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{key}: expected a number, got {value!r}")
        if not math.isfinite(float(value)):
            raise ConfigError(f"{key}: expected a finite number, got {value!r}")
        return float(value)
    if tp is str:
        if not isinstance(value, str):
            raise ConfigError(f"{key}: expected a string, got {value!r}")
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
