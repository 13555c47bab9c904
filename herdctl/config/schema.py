"""Typed configuration schemas, and where the ``conf/`` tree is.

YAML under ``conf/`` holds the values; these dataclasses hold the schema: types and allowed ranges.
:func:`from_mapping` turns a (Hydra-composed) mapping into a frozen dataclass and rejects unknown keys and
wrong types, naming the key; each ``validate`` rejects values out of range. The core of herdctl takes these
dataclasses, so it can be used from plain Python without Hydra. A schema marked :func:`conf_defaults` takes
its defaults from the default config composed from the YAML (the presets ``conf/config.yaml``'s defaults list
picks), so that each default is written once, where users read it, and ``Schema()`` in Python is the setup
``herdctl train`` runs with no overrides.
"""

from __future__ import annotations

import copy
import dataclasses
import functools
import math
import os
import types
import typing
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TypeVar

from omegaconf import DictConfig, OmegaConf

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


# The user's own conf/ tree; ``herdctl --config-dir DIR`` sets it for its process and the jobs that starts.
CONF_ENV_VAR = "HERDCTL_CONF_DIR"
# Where the wheel ships conf/ inside the package (pyproject.toml's package-dir maps the repository's
# top-level conf/ there; setup.py lists its folders).
PACKAGED_CONF = "conf"


def conf_dir() -> Path:
    """The ``conf/`` tree every command composes: ``$HERDCTL_CONF_DIR``, a user's own tree (``herdctl
    --config-dir DIR`` sets it, so the option wins over a variable already set, and sweeps' jobs in other
    processes read the same tree), else herdctl's own (:func:`herdctl_conf_dir`)."""
    override = os.environ.get(CONF_ENV_VAR)
    if not override:
        return herdctl_conf_dir()
    path = Path(override)
    if not (path / "config.yaml").is_file():
        raise ConfigError(
            f"{CONF_ENV_VAR}={override} has no config.yaml: set it (or --config-dir) to a conf/ tree"
        )
    return path


def herdctl_conf_dir() -> Path:
    """herdctl's own ``conf/`` tree, the first of: ``herdctl/conf`` inside the installed package (the copy a
    wheel or ``pip install .`` ships, found through importlib.resources), and the repository's top-level
    ``conf/`` beside the ``herdctl`` package of a source checkout. The schemas' defaults come from here,
    whichever tree a user composes (:func:`conf_defaults`)."""
    from importlib import resources

    packaged = resources.files("herdctl") / PACKAGED_CONF
    candidates = [
        packaged if isinstance(packaged, Path) else None,
        Path(__file__).resolve().parents[2] / "conf",
    ]
    for path in candidates:
        if path is not None and (path / "config.yaml").is_file():
            return path
    looked = ", ".join(str(p) for p in candidates if p is not None)
    raise ConfigError(f"no conf/ tree with a config.yaml in {looked}: set {CONF_ENV_VAR} or --config-dir")


def use_conf_dir(path: Path) -> Path:
    """Make ``path`` the ``conf/`` tree of this process and of the processes it starts (what
    ``herdctl --config-dir`` does); a folder with no ``config.yaml`` is refused by name."""
    path = path.expanduser().resolve()
    if not (path / "config.yaml").is_file():
        raise ConfigError(f"--config-dir {path} has no config.yaml: allowed a conf/ tree like herdctl's own")
    os.environ[CONF_ENV_VAR] = str(path)
    return path


# Keys of a defaults list that pick a preset of Hydra's own groups (the launcher): no schema reads them.
_HYDRA_GROUP = "hydra"


def _read_yaml(path: Path) -> tuple[dict[str, Any], bool]:
    """A config file's mapping and whether its ``# @package _global_`` header puts it at the root."""
    import yaml

    if not path.is_file():
        raise ConfigError(f"{path} does not exist: a defaults list names it")
    text = path.read_text(encoding="utf-8")
    # libyaml's safe loader where PyYAML was built with it: the same mapping, about ten times faster
    data = yaml.load(text, Loader=getattr(yaml, "CSafeLoader", yaml.SafeLoader)) or {}
    if not isinstance(data, dict):
        raise ConfigError(f"{path} must be a mapping of keys to give a schema its defaults")
    header = next((line for line in text.splitlines() if line.strip()), "")
    return data, header.replace(" ", "") == "#@package_global_"


def _merge(into: dict[str, Any], data: Mapping[str, Any]) -> None:
    """Merge ``data`` into ``into`` as Hydra merges configs: mappings key by key, anything else replaced."""
    for key, value in data.items():
        if isinstance(value, Mapping) and isinstance(into.get(key), dict):
            _merge(into[key], value)
        else:
            into[key] = copy.deepcopy(value) if isinstance(value, (dict, list)) else value


def _merge_at(into: dict[str, Any], package: str, data: Mapping[str, Any]) -> None:
    for part in package.split(".") if package else ():
        into = into.setdefault(part, {})
    _merge(into, data)


def _entries(path: Path, defaults: Any) -> list[tuple[str | None, str]]:
    """A defaults list as ``(subgroup or None, name)`` pairs; ``(None, "_self_")`` marks the file's own keys
    (at the end where the list does not place them, as in Hydra 1.1 and later)."""
    entries: list[tuple[str | None, str]] = []
    for entry in defaults or []:
        if isinstance(entry, str):
            entries.append((None, entry))
        elif isinstance(entry, Mapping) and len(entry) == 1:
            ((group, name),) = entry.items()
            entries.append((str(group), str(name)))
        else:
            raise ConfigError(f"{path}: defaults entry {entry!r} is not one herdctl's schemas can follow")
    if (None, "_self_") not in entries:
        entries.append((None, "_self_"))
    return entries


def _group_preset(conf: Path, group: str, name: str) -> tuple[dict[str, Any], bool]:
    """``conf/<group>/<name>.yaml`` with its defaults list followed: a plain entry is a preset of the same
    group merged in its place, ``sub: name`` a preset of the subgroup ``<group>/sub`` under the key ``sub``
    (the two forms herdctl's presets use; any other is refused by name). Returns the mapping and whether
    it belongs at the root (``# @package _global_``)."""
    path = conf / group / f"{name}.yaml"
    data, at_root = _read_yaml(path)
    merged: dict[str, Any] = {}
    for sub, entry in _entries(path, data.pop("defaults", None)):
        if sub is None and entry == "_self_":
            _merge(merged, data)
        elif sub is None:
            _merge(merged, _group_preset(conf, group, entry)[0])
        elif sub.startswith(("override ", "/")) or "@" in sub:
            raise ConfigError(
                f"{path}: defaults entry {sub}: {entry} is not one herdctl's schemas can follow"
            )
        else:
            _merge_at(merged, sub.replace("/", "."), _group_preset(conf, f"{group}/{sub}", entry)[0])
    return merged, at_root


@functools.cache
def _composed_default(conf: Path, picks: tuple[tuple[str, str], ...]) -> dict[str, Any]:
    root, _ = _read_yaml(conf / "config.yaml")
    entries = _entries(conf / "config.yaml", root.pop("defaults", None))
    root.pop(_HYDRA_GROUP, None)  # Hydra's own settings, not part of a composed job config
    chosen = dict(picks)
    composed: dict[str, Any] = {}
    for group, name in entries:
        if group is None and name == "_self_":
            _merge(composed, root)
        elif group is None or group.startswith(("override ", _HYDRA_GROUP)):
            if group is None or not group.removeprefix("override ").startswith(_HYDRA_GROUP):
                raise ConfigError(f"conf/config.yaml: defaults entry {group or name!r} is not a group choice")
        else:
            values, at_root = _group_preset(conf, group, chosen.pop(group, name))
            _merge_at(composed, "" if at_root else group.replace("/", "."), values)
    if chosen:
        group = next(iter(chosen))
        raise ConfigError(f"{group} is not a group conf/config.yaml's defaults list picks a preset of")
    return composed


def default_values(key: str | None = None, preset: str | None = None) -> dict[str, Any]:
    """The mapping at the dotted ``key`` of herdctl's default config, as Hydra composes it from herdctl's own
    ``conf/`` tree with no overrides (``conf/config.yaml``'s defaults list picks each group's preset), read
    straight from the YAML: e.g. ``default_values("shield")`` is ``conf/shield/drones.yaml`` merged onto
    ``full.yaml``. Interpolations stay unresolved.

    Args:
        key: e.g. ``"reward.drone_cattle"``; ``None``: the whole config.
        preset: ``"group/name"`` composes with that group's preset instead of the default one
            (``"controller/cbf"``: as ``controller=cbf``).
    """
    picks: tuple[tuple[str, str], ...] = ()
    if preset is not None:
        group, _, name = preset.rpartition("/")
        picks = ((group, name),)
    data: Any = _composed_default(herdctl_conf_dir(), picks)
    for part in key.split(".") if key else ():
        if not isinstance(data, Mapping) or part not in data:
            where = f" with {preset}" if preset else ""
            raise ConfigError(f"the default config{where} has no key {key}")
        data = data[part]
    return data


def preset_config(cls: type[T], key: str, preset: str) -> T:
    """The schema ``cls`` of the mapping at ``key`` in the default config composed with ``preset`` picked:
    e.g. ``preset_config(ShieldConfig, "shield", "shield/off")`` is ``shield=off``'s shield."""
    return from_mapping(cls, default_values(key, preset), key)


def conf_defaults(key: str | None = None, preset: str | None = None) -> Callable[[type[T]], type[T]]:
    """Class decorator, placed below ``@dataclass``: every field written without a default takes the value
    at ``key.<field>`` of the default config herdctl's own ``conf/`` tree composes (:func:`default_values`),
    checked and converted as :func:`from_mapping` does, when an instance is made without it. So the YAML,
    with its units and sources, is the one place a default is written, and ``Schema()`` in Python is the
    setup ``herdctl train`` runs with no overrides: the preset a group's defaults list picks, not one named
    here.

    Args:
        key: the dotted path of the schema's mapping in the composed config, e.g. ``"reward.terminal"``;
            ``None``: the root.
        preset: for a schema of a preset the default config does not pick (``"controller/cbf"``), compose
            with that one instead.
    """

    def decorate(cls: type[T]) -> type[T]:
        for name in cls.__dict__.get("__annotations__", {}):
            if name not in cls.__dict__:
                factory = functools.partial(_preset_default, cls, key, preset, name)
                setattr(cls, name, dataclasses.field(default_factory=factory))
        return cls

    return decorate


def _preset_default(cls: type, key: str | None, preset: str | None, name: str) -> Any:
    data = default_values(key, preset)
    where = f"{key}.{name}" if key else name
    if name not in data:
        with_preset = f" with {preset}" if preset else ""
        raise ConfigError(
            f"the default config{with_preset} has no key {where}: {cls.__name__} takes its defaults from it"
        )
    return _coerce(data[name], typing.get_type_hints(cls)[name], where)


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
        require(self.position_gain >= 0, f"{prefix}.position_gain", self.position_gain, ">= 0")
        require(self.velocity_gain >= 0, f"{prefix}.velocity_gain", self.velocity_gain, ">= 0")
        require(self.drift_speed >= 0, f"{prefix}.drift_speed", self.drift_speed, ">= 0 m/s")
        require(self.drift_turn_sd >= 0, f"{prefix}.drift_turn_sd", self.drift_turn_sd, ">= 0 rad/sqrt(s)")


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
        require(self.speed_sd >= 0, f"{prefix}.speed_sd", self.speed_sd, ">= 0 m/s")
        require(self.correlation_time > 0, f"{prefix}.correlation_time", self.correlation_time, "> 0 s")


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
        require(self.radius > 0, f"{prefix}.radius", self.radius, "> 0 m")
        require(self.sharpness > 0, f"{prefix}.sharpness", self.sharpness, "> 0 m")
        require(self.response_time >= 0, f"{prefix}.response_time", self.response_time, ">= 0 s")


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
        require(self.reaction_time > 0, f"{prefix}.reaction_time", self.reaction_time, "> 0 s")
        require(self.delay >= 0, f"{prefix}.delay", self.delay, ">= 0 s")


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
@conf_defaults("env.drone")
class DroneConfig:
    """Drone flight limits and the kinematic backend's response."""

    max_speed: float
    altitude: float
    time_constant: float
    max_acceleration: float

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
@conf_defaults("env.scenario")
class ScenarioConfig:
    """Spawn distribution of an episode (docs/facts.md section 2)."""

    herd_distance_min: float
    herd_distance_max: float
    herd_half_width: float
    cow_min_separation: float
    drone_spawn: str
    drone_spawn_half_width: float
    drone_min_separation: float
    drone_grid_spacing: float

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
        require(self.distance >= 0, f"{prefix}.distance", self.distance, ">= 0 m")
        require(self.radius > 0, f"{prefix}.radius", self.radius, "> 0 m")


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


def to_container(cfg: DictConfig | dict[str, Any]) -> dict[str, Any]:
    """A plain dict of a composed config, interpolations resolved."""
    if isinstance(cfg, DictConfig):
        return OmegaConf.to_container(cfg, resolve=True)  # type: ignore[return-value]
    return dict(cfg)


def world_config(cfg: DictConfig | dict[str, Any]) -> WorldConfig:
    """The validated :class:`WorldConfig` of a composed config (its ``env``, ``drones`` and ``shield``
    groups). A config saved before the ``shield`` group (herdctl 43b66e6 and older) reads as
    :func:`legacy_shield` says; one saved with ``shield.solver=numpy`` (before the compiled loop) as
    ``exact``, the same solutions."""
    data = to_container(cfg)
    env = dict(data.get("env", {}))
    avoidance = env.pop("avoidance", None)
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
