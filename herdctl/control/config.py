"""Typed configuration of the controllers (YAML values under ``conf/controller/``).

:class:`CBFConfig` holds every parameter of the rule-based CBF herder of Nguyen et al. (2024), docs/facts.md
section 4; load it with :meth:`CBFConfig.from_mapping`, which rejects unknown keys and wrong types by name
(:func:`herdctl.config.mapping.from_mapping`) and then checks ranges.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from herdctl.config.defaults import conf_defaults
from herdctl.config.mapping import (
    from_mapping,
    require,
    require_at_least,
    require_non_negative,
    require_positive,
)
from herdctl.errors import ConfigError


@dataclass(frozen=True)
@conf_defaults("controller.nominal", preset="controller/cbf")
class NominalConfig:
    """Edge following: ``u_nom = k_v (v_des - v_i)`` with
    ``v_des = sum_j k_f f(||x_ij||) x_hat_ij + sum_k k_r f_r(||x_ik||) x_hat_ik`` (docs/facts.md section 4).

    ``f(r) = -(1 - exp(-(r - d) / length_scale))^3`` is the attraction-repulsion law (zero at ``r = d``,
    attraction saturating at -1 beyond, exponential repulsion inside); ``x_ij = x_i - x_j`` points from the
    animal (or drone) to the drone.
    """

    velocity_gain: float
    animal_gain: float
    animal_distance: float
    animal_neighbours: int
    length_scale: float
    drone_gain: float
    drone_neighbours: int
    drone_term_tangential: bool
    drone_spacing: float | None
    drone_spacing_min: float
    drone_spacing_max: float
    repulsion_cap: float
    max_speed: float | None

    def validate(self, prefix: str) -> None:
        require_positive(self, prefix, velocity_gain="1/s")
        require_non_negative(self, prefix, animal_gain="m/s")
        require_positive(self, prefix, animal_distance="m")
        require_at_least(self, prefix, 1, "animal_neighbours")
        require_positive(self, prefix, length_scale="m")
        require_non_negative(self, prefix, drone_gain="m/s")
        require_at_least(self, prefix, 0, "drone_neighbours")
        if self.drone_spacing is not None:
            require(self.drone_spacing > 0, f"{prefix}.drone_spacing", self.drone_spacing, "> 0 m or null")
        require_positive(self, prefix, drone_spacing_min="m")
        require(
            self.drone_spacing_max >= self.drone_spacing_min,
            f"{prefix}.drone_spacing_max",
            self.drone_spacing_max,
            f">= drone_spacing_min ({self.drone_spacing_min} m)",
        )
        require_positive(self, prefix, repulsion_cap="")
        if self.max_speed is not None:
            require(self.max_speed > 0, f"{prefix}.max_speed", self.max_speed, "> 0 m/s or null")


@dataclass(frozen=True)
@conf_defaults("controller.convergence", preset="controller/cbf")
class ConvergenceConfig:
    """Convergence around the herd: every drone's nearest-animal distance varies by less than
    ``tolerance`` (max - min) over the last ``window`` seconds."""

    window: float
    tolerance: float

    def validate(self, prefix: str) -> None:
        require_positive(self, prefix, window="s", tolerance="m")


@dataclass(frozen=True)
@conf_defaults("controller.drive", preset="controller/cbf")
class DriveConfig:
    """Leader selection and herd driving, once the drones have converged around the herd.

    The leader is the drone nearest the point behind the herd (seen from the target). Its nominal velocity
    is rotated by +-pi/2 (the sign that shortens the way) so that it follows the herd's edge round to that
    point; there it closes to ``standoff`` and pushes the herd towards ``target``.
    """

    enabled: bool
    target: tuple[float, float]
    standoff: float
    circle_speed: float
    bearing_tolerance: float

    def validate(self, prefix: str) -> None:
        require_positive(self, prefix, standoff="m")
        require_non_negative(self, prefix, circle_speed="m/s")
        require(
            0 < self.bearing_tolerance < 3.14159,
            f"{prefix}.bearing_tolerance",
            self.bearing_tolerance,
            "(0, pi) rad",
        )


@dataclass(frozen=True)
@conf_defaults("controller.safety", preset="controller/cbf")
class SafetyConfig:
    """The QP safety filter's constraints (docs/facts.md section 4): minimum drone-drone and drone-animal
    distances and the maximum drone-drone distance as braking-distance CBFs, and input bounds."""

    drone_distance: float
    animal_distance: float
    max_drone_distance: float
    margin: float
    braking_acceleration: float
    max_acceleration: float | None
    max_speed: float | None
    polygon_sides: int
    drone_neighbours: int
    animal_neighbours: int

    def validate(self, prefix: str) -> None:
        require_positive(self, prefix, drone_distance="m", animal_distance="m")
        require(
            self.max_drone_distance > self.drone_distance + self.margin,
            f"{prefix}.max_drone_distance",
            self.max_drone_distance,
            f"> drone_distance + margin ({self.drone_distance + self.margin} m)",
        )
        require_non_negative(self, prefix, margin="m")
        require_positive(self, prefix, braking_acceleration="m/s^2")
        if self.max_acceleration is not None:
            require(
                self.max_acceleration >= self.braking_acceleration,
                f"{prefix}.max_acceleration",
                self.max_acceleration,
                f">= braking_acceleration ({self.braking_acceleration} m/s^2) or null",
            )
        if self.max_speed is not None:
            require(self.max_speed > 0, f"{prefix}.max_speed", self.max_speed, "> 0 m/s or null")
        require_at_least(self, prefix, 4, "polygon_sides")
        require_at_least(self, prefix, 1, "drone_neighbours", "animal_neighbours")


@dataclass(frozen=True)
@conf_defaults("controller.qp", preset="controller/cbf")
class QPConfig:
    """The per-drone QP over ``x = [u_x, u_y, omega, delta]``: minimise
    ``||u - u_nom||^2 + decay_weight (omega - decay_rate)^2 + slack_weight delta^2`` (optimal-decay CBF:
    each constraint is ``h_dot + omega h (+ delta) >= 0`` with the decay ``omega`` a decision variable)."""

    decay_rate: float
    decay_weight: float
    slack_weight: float
    tolerance: float

    def validate(self, prefix: str) -> None:
        require_non_negative(self, prefix, decay_rate="1/s")
        require_positive(self, prefix, decay_weight="", slack_weight="")
        require_non_negative(self, prefix, tolerance="")


@dataclass(frozen=True)
@conf_defaults("controller", preset="controller/cbf")
class CBFConfig:
    """The rule-based CBF herder (Nguyen et al. 2024; docs/facts.md section 4),
    ``conf/controller/cbf.yaml``."""

    nominal: NominalConfig
    convergence: ConvergenceConfig
    drive: DriveConfig
    safety: SafetyConfig
    qp: QPConfig

    def validate(self, prefix: str = "controller") -> None:
        self.nominal.validate(f"{prefix}.nominal")
        self.convergence.validate(f"{prefix}.convergence")
        self.drive.validate(f"{prefix}.drive")
        self.safety.validate(f"{prefix}.safety")
        self.qp.validate(f"{prefix}.qp")
        require(
            self.nominal.animal_distance > self.safety.animal_distance + self.safety.margin,
            f"{prefix}.nominal.animal_distance",
            self.nominal.animal_distance,
            f"> safety.animal_distance + margin ({self.safety.animal_distance + self.safety.margin} m)",
        )

    @classmethod
    def from_mapping(cls, data: Mapping[str, Any], prefix: str = "controller") -> CBFConfig:
        """Strictly load ``data`` (a plain or composed mapping; a ``name`` key is allowed and ignored)
        and validate it."""
        values = {k: v for k, v in data.items() if k != "name"}
        config = from_mapping(cls, values, prefix)
        config.validate(prefix)
        return config


# Targets of the rush test controller (``controller.target``).
RUSH_TARGETS: tuple[str, ...] = ("herd", "drone")


@dataclass(frozen=True)
@conf_defaults("controller", preset="controller/rush")
class RushConfig:
    """The rush test controller (:mod:`herdctl.control.rush`), ``conf/controller/rush.yaml``."""

    target: str

    def validate(self, prefix: str = "controller") -> None:
        if self.target not in RUSH_TARGETS:
            raise ConfigError(
                f"{prefix}.target={self.target!r} is unknown: allowed {', '.join(RUSH_TARGETS)}"
            )

    @classmethod
    def from_mapping(cls, data: Mapping[str, Any], prefix: str = "controller") -> RushConfig:
        """Strictly load ``data`` (a ``name`` key is allowed and ignored) and validate it."""
        config = from_mapping(cls, {k: v for k, v in data.items() if k != "name"}, prefix)
        config.validate(prefix)
        return config


# What the Strombom herder's drones do once their sector is collected (``controller.mode``).
STROMBOM_MODES: tuple[str, ...] = ("auto", "encircle", "drive")


@dataclass(frozen=True)
@conf_defaults("controller", preset="controller/strombom")
class StrombomConfig:
    """Strombom et al. (2014) collect-and-drive shepherding, split over the herd's perimeter
    (:mod:`herdctl.control.strombom`), ``conf/controller/strombom.yaml``.

    Strombom's single shepherd collects the agent furthest from the herd's centre of mass (GCM) when it
    lies beyond ``f(N) = r_a N^(2/3)``, moving to ``collect_offset`` behind it; otherwise it drives from
    ``r_a sqrt(N)`` behind the GCM. Here each drone plays that rule on its own angular sector of the herd.
    ``None`` values are derived from the world (see the YAML).
    """

    # auto: drive where the world has a goal paddock (task=drive), else encircle; encircle: hold the
    # sector's edge; drive: the drone behind the herd drives it to the goal paddock
    mode: str
    agent_distance: float | None
    collect_threshold: float | None
    collect_offset: float
    drive_distance: float | None
    hold_margin: float
    stop_distance: float
    drive_arc: float  # rad: drive mode's arc behind the herd (0: one driver, the others flank)
    gain: float
    max_speed: float

    def validate(self, prefix: str = "controller") -> None:
        if self.mode not in STROMBOM_MODES:
            raise ConfigError(f"{prefix}.mode={self.mode!r} is unknown: allowed {', '.join(STROMBOM_MODES)}")
        for key in ("agent_distance", "collect_threshold", "drive_distance"):
            value = getattr(self, key)
            if value is not None:
                require(value > 0, f"{prefix}.{key}", value, "> 0 m or null")
        require_non_negative(self, prefix, collect_offset="m", hold_margin="m", stop_distance="m")
        require(0 <= self.drive_arc <= 2 * math.pi, f"{prefix}.drive_arc", self.drive_arc, "[0, 2 pi] rad")
        require_positive(self, prefix, gain="1/s", max_speed="m/s")

    @classmethod
    def from_mapping(cls, data: Mapping[str, Any], prefix: str = "controller") -> StrombomConfig:
        """Strictly load ``data`` (a ``name`` key is allowed and ignored) and validate it."""
        config = from_mapping(cls, {k: v for k, v in data.items() if k != "name"}, prefix)
        config.validate(prefix)
        return config
