"""Typed configuration of the controllers (YAML values under ``conf/controller/``).

:class:`CBFConfig` holds every parameter of the rule-based CBF herder of Nguyen et al. (2024), FACTS.md
section 4; load it with :meth:`CBFConfig.from_mapping`, which rejects unknown keys and wrong types by name
(:func:`herdctl.config.from_mapping`) and then checks ranges.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from herdctl.config import from_mapping, require
from herdctl.errors import ConfigError


@dataclass(frozen=True)
class NominalConfig:
    """Edge following: ``u_nom = k_v (v_des - v_i)`` with
    ``v_des = sum_j k_f f(||x_ij||) x_hat_ij + sum_k k_r f_r(||x_ik||) x_hat_ik`` (FACTS.md section 4).

    ``f(r) = -(1 - exp(-(r - d) / length_scale))^3`` is the attraction-repulsion law (zero at ``r = d``,
    attraction saturating at -1 beyond, exponential repulsion inside); ``x_ij = x_i - x_j`` points from the
    animal (or drone) to the drone.
    """

    velocity_gain: float = 2.0  # k_v, 1/s; <= 1/time_constant keeps v + tau u_nom inside the speed bound
    animal_gain: float = 0.6  # k_f, m/s: each attracting animal adds up to this much desired speed
    animal_distance: float = 1.6  # d, m: desired drone-to-animal distance (zero of f)
    animal_neighbours: int = 3  # the "nearby animals": the k nearest cows of each drone
    length_scale: float = 2.0  # m, the 2 in exp(-(r - d)/2)
    drone_gain: float = 1.5  # k_r, m/s: the drone-drone term of the same law
    drone_neighbours: int = 2  # nearest drones in the drone-drone term (ring neighbours)
    drone_term_tangential: bool = True  # keep only the drone-drone term's part along the herd's edge
    # Desired drone spacing, m; None spaces the drones evenly on a ring around the herd:
    # d_r = 2 pi (R_herd + d) / N with R_herd the herd's distribution range and N the active drones.
    drone_spacing: float | None = None
    drone_spacing_min: float = 2.5  # m, lower clip of the ring spacing
    drone_spacing_max: float = 6.0  # m, upper clip of the ring spacing
    repulsion_cap: float = 3.0  # largest value of f: the exponential repulsion saturates here
    # Top speed of v_des, m/s; None: the speed bound x cos(pi/sides) - time_constant x braking_acceleration,
    # the fastest a drone may fly and still brake in any direction within its command bound.
    max_speed: float | None = None

    def validate(self, prefix: str) -> None:
        require(self.velocity_gain > 0, f"{prefix}.velocity_gain", self.velocity_gain, "> 0 1/s")
        require(self.animal_gain >= 0, f"{prefix}.animal_gain", self.animal_gain, ">= 0 m/s")
        require(self.animal_distance > 0, f"{prefix}.animal_distance", self.animal_distance, "> 0 m")
        require(
            self.animal_neighbours >= 1,
            f"{prefix}.animal_neighbours",
            self.animal_neighbours,
            "an integer >= 1",
        )
        require(self.length_scale > 0, f"{prefix}.length_scale", self.length_scale, "> 0 m")
        require(self.drone_gain >= 0, f"{prefix}.drone_gain", self.drone_gain, ">= 0 m/s")
        require(
            self.drone_neighbours >= 0, f"{prefix}.drone_neighbours", self.drone_neighbours, "an integer >= 0"
        )
        if self.drone_spacing is not None:
            require(self.drone_spacing > 0, f"{prefix}.drone_spacing", self.drone_spacing, "> 0 m or null")
        require(self.drone_spacing_min > 0, f"{prefix}.drone_spacing_min", self.drone_spacing_min, "> 0 m")
        require(
            self.drone_spacing_max >= self.drone_spacing_min,
            f"{prefix}.drone_spacing_max",
            self.drone_spacing_max,
            f">= drone_spacing_min ({self.drone_spacing_min} m)",
        )
        require(self.repulsion_cap > 0, f"{prefix}.repulsion_cap", self.repulsion_cap, "> 0")
        if self.max_speed is not None:
            require(self.max_speed > 0, f"{prefix}.max_speed", self.max_speed, "> 0 m/s or null")


@dataclass(frozen=True)
class ConvergenceConfig:
    """Convergence around the herd: every drone's nearest-animal distance varies by less than
    ``tolerance`` (max - min) over the last ``window`` seconds."""

    window: float = 2.0  # s
    tolerance: float = 0.1  # m

    def validate(self, prefix: str) -> None:
        require(self.window > 0, f"{prefix}.window", self.window, "> 0 s")
        require(self.tolerance > 0, f"{prefix}.tolerance", self.tolerance, "> 0 m")


@dataclass(frozen=True)
class DriveConfig:
    """Leader selection and herd driving, once the drones have converged around the herd.

    The leader is the drone nearest the point behind the herd (seen from the target). Its nominal velocity
    is rotated by +-pi/2 (the sign that shortens the way) so that it follows the herd's edge round to that
    point; there it closes to ``standoff`` and pushes the herd towards ``target``.
    """

    enabled: bool = False
    target: tuple[float, float] = (0.0, 0.0)  # m, world frame
    standoff: float = 0.7  # m, leader's desired distance to the animals while pushing (< cows' 1.1 m)
    circle_speed: float = 1.0  # m/s, leader's speed along the herd edge while rotating to the back
    bearing_tolerance: float = 0.3  # rad, leader counts as behind the herd within this bearing error

    def validate(self, prefix: str) -> None:
        require(self.standoff > 0, f"{prefix}.standoff", self.standoff, "> 0 m")
        require(self.circle_speed >= 0, f"{prefix}.circle_speed", self.circle_speed, ">= 0 m/s")
        require(
            0 < self.bearing_tolerance < 3.14159,
            f"{prefix}.bearing_tolerance",
            self.bearing_tolerance,
            "(0, pi) rad",
        )


@dataclass(frozen=True)
class SafetyConfig:
    """The QP safety filter's constraints (FACTS.md section 4): minimum drone-drone and drone-animal
    distances and the maximum drone-drone distance as braking-distance CBFs, and input bounds."""

    drone_distance: float = 0.35  # m, minimum drone-drone distance (> the paper's 0.2 m collision)
    animal_distance: float = 0.5  # m, minimum drone-animal distance
    max_drone_distance: float = 7.5  # m, to the nearest other drone (< the 8 m episode end)
    margin: float = 0.1  # m, added to the minimum distances inside the CBF (covers the 60 Hz hold)
    braking_acceleration: float = 2.0  # a_i, m/s^2: deceleration each drone budgets for in the CBFs
    max_acceleration: float | None = None  # u_max, m/s^2; None: the drones' max_acceleration
    max_speed: float | None = None  # m/s; None: the drones' max_speed
    polygon_sides: int = 8  # |u| <= u_max and |v_cmd| <= v_max as inscribed regular polygons
    drone_neighbours: int = 4  # nearest drones constrained per drone
    animal_neighbours: int = 4  # nearest animals constrained per drone

    def validate(self, prefix: str) -> None:
        require(self.drone_distance > 0, f"{prefix}.drone_distance", self.drone_distance, "> 0 m")
        require(self.animal_distance > 0, f"{prefix}.animal_distance", self.animal_distance, "> 0 m")
        require(
            self.max_drone_distance > self.drone_distance + self.margin,
            f"{prefix}.max_drone_distance",
            self.max_drone_distance,
            f"> drone_distance + margin ({self.drone_distance + self.margin} m)",
        )
        require(self.margin >= 0, f"{prefix}.margin", self.margin, ">= 0 m")
        require(
            self.braking_acceleration > 0,
            f"{prefix}.braking_acceleration",
            self.braking_acceleration,
            "> 0 m/s^2",
        )
        if self.max_acceleration is not None:
            require(
                self.max_acceleration >= self.braking_acceleration,
                f"{prefix}.max_acceleration",
                self.max_acceleration,
                f">= braking_acceleration ({self.braking_acceleration} m/s^2) or null",
            )
        if self.max_speed is not None:
            require(self.max_speed > 0, f"{prefix}.max_speed", self.max_speed, "> 0 m/s or null")
        require(self.polygon_sides >= 4, f"{prefix}.polygon_sides", self.polygon_sides, "an integer >= 4")
        require(
            self.drone_neighbours >= 1, f"{prefix}.drone_neighbours", self.drone_neighbours, "an integer >= 1"
        )
        require(
            self.animal_neighbours >= 1,
            f"{prefix}.animal_neighbours",
            self.animal_neighbours,
            "an integer >= 1",
        )


@dataclass(frozen=True)
class QPConfig:
    """The per-drone QP over ``x = [u_x, u_y, omega, delta]``: minimise
    ``||u - u_nom||^2 + decay_weight (omega - decay_rate)^2 + slack_weight delta^2`` (optimal-decay CBF:
    each constraint is ``h_dot + omega h (+ delta) >= 0`` with the decay ``omega`` a decision variable)."""

    decay_rate: float = 2.0  # omega_0, 1/s: the decay the QP prefers
    decay_weight: float = 1.0  # (m/s^2)^2 per (1/s)^2
    slack_weight: float = 1.0e4  # (m/s^2)^2 per (1/s^2)^2 of relaxation of a soft constraint
    tolerance: float = 1.0e-9  # a nominal command passes unfiltered if it meets every row within this

    def validate(self, prefix: str) -> None:
        require(self.decay_rate >= 0, f"{prefix}.decay_rate", self.decay_rate, ">= 0 1/s")
        require(self.decay_weight > 0, f"{prefix}.decay_weight", self.decay_weight, "> 0")
        require(self.slack_weight > 0, f"{prefix}.slack_weight", self.slack_weight, "> 0")
        require(self.tolerance >= 0, f"{prefix}.tolerance", self.tolerance, ">= 0")


@dataclass(frozen=True)
class CBFConfig:
    """The rule-based CBF herder (Nguyen et al. 2024; FACTS.md section 4), ``conf/controller/cbf.yaml``."""

    nominal: NominalConfig = field(default_factory=NominalConfig)
    convergence: ConvergenceConfig = field(default_factory=ConvergenceConfig)
    drive: DriveConfig = field(default_factory=DriveConfig)
    safety: SafetyConfig = field(default_factory=SafetyConfig)
    qp: QPConfig = field(default_factory=QPConfig)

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
class RushConfig:
    """The rush test controller (:mod:`herdctl.control.rush`), ``conf/controller/rush.yaml``."""

    target: str = "herd"  # herd: the herd's centroid; drone: the nearest other drone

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
    mode: str = "auto"
    agent_distance: float | None = None  # r_a, m; None: env.cattle.lattice_distance
    collect_threshold: float | None = None  # f(N), m; None: r_a N^(2/3)
    collect_offset: float = 0.8  # m behind the sector's furthest cow, seen from the GCM
    drive_distance: float | None = None  # m from the GCM; None: r_a sqrt(N)
    hold_margin: float = 1.5  # m beyond the sector's furthest cow: the least hold radius
    stop_distance: float = 0.6  # m: a drone this close to any cow holds still
    drive_arc: float = 2.0944  # rad: drive mode's arc behind the herd (0: one driver, the others flank)
    gain: float = 1.0  # 1/s: commanded velocity per metre of (polar) position error
    max_speed: float = 1.5  # m/s, top commanded speed

    def validate(self, prefix: str = "controller") -> None:
        if self.mode not in STROMBOM_MODES:
            raise ConfigError(f"{prefix}.mode={self.mode!r} is unknown: allowed {', '.join(STROMBOM_MODES)}")
        for key in ("agent_distance", "collect_threshold", "drive_distance"):
            value = getattr(self, key)
            if value is not None:
                require(value > 0, f"{prefix}.{key}", value, "> 0 m or null")
        require(self.collect_offset >= 0, f"{prefix}.collect_offset", self.collect_offset, ">= 0 m")
        require(self.hold_margin >= 0, f"{prefix}.hold_margin", self.hold_margin, ">= 0 m")
        require(self.stop_distance >= 0, f"{prefix}.stop_distance", self.stop_distance, ">= 0 m")
        require(0 <= self.drive_arc <= 2 * math.pi, f"{prefix}.drive_arc", self.drive_arc, "[0, 2 pi] rad")
        require(self.gain > 0, f"{prefix}.gain", self.gain, "> 0 1/s")
        require(self.max_speed > 0, f"{prefix}.max_speed", self.max_speed, "> 0 m/s")

    @classmethod
    def from_mapping(cls, data: Mapping[str, Any], prefix: str = "controller") -> StrombomConfig:
        """Strictly load ``data`` (a ``name`` key is allowed and ignored) and validate it."""
        config = from_mapping(cls, {k: v for k, v in data.items() if k != "name"}, prefix)
        config.validate(prefix)
        return config
