"""Rigid-body quadrotor drones in pybullet: ``env.backend=pybullet`` (FACTS section 3).

Card:
    bodies: one Crazyflie 2.x per flying drone slot, from ``assets/cf2x.urdf`` (mass, inertia, rotor layout
        and collision cylinder are read from that file); inactive slots have no body.
    worlds: one pybullet client per world, DIRECT mode; ``env.pybullet.gui`` shows world 0 in a window.
    timing: ``physics_hz / control_hz`` physics steps per control step (240/60 Hz by default); the
        attitude loop runs at ``env.pybullet.attitude_hz`` (120 Hz by default: at 60 Hz FACTS' attitude
        gains limit-cycle). Rotor speeds are held over an attitude period, the thrust vector over a control
        period.
    command: planar velocity ``(W, D, 2)`` in m/s; altitude target ``drone.altitude``; yaw target 0.
    controller: cascaded PID (velocity -> thrust vector -> attitude -> motor PWM -> rpm), batched in NumPy
        over every flying drone of every world; motors apply thrust ``kf rpm^2`` and drag torque
        ``km rpm^2`` per rotor.
    out: planar position and velocity ``(W, D, 2)``, the 10-value own state ``(W, D, 10)`` from the bodies'
        real attitude and rates, and drone-drone collisions from contact points and from distances.

Frames: world x, y horizontal and z up; body x forward, y left, z up. Roll, pitch and yaw are Z-Y-X Euler
angles (``R = Rz(yaw) Ry(pitch) Rx(roll)``): a positive pitch tilts the thrust towards +x, a positive roll
towards -y, as in :class:`herdctl.world.drones.KinematicDrones`.

Each rotor's thrust and drag torque act on the one rigid body; they are applied as their resultant, a
thrust along body z at the centre of mass and a body torque. For a rigid body that is exactly the effect of
the four forces at the rotor positions, at two pybullet calls per drone instead of five.
"""

from __future__ import annotations

import dataclasses
import math
import os
import re
import sys
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import NamedTuple

import numpy as np
import pybullet

from herdctl.config import DroneConfig, EnvConfig, PybulletConfig
from herdctl.errors import ConfigError
from herdctl.metrics import COLLISION_DISTANCE
from herdctl.world.drones import GRAVITY, OWN_STATE_SIZE, DroneBackend, KinematicDrones, clip_speed

CF2X_URDF = Path(str(resources.files("herdctl.world") / "assets" / "cf2x.urdf"))

# The floor touches drones below this altitude only (its contact pairs would dominate the physics step).
FLOOR_CONTACT_ALTITUDE = 0.15  # m

# pybullet's URDF loader recomputes inertia from the collision shape and meshes cylinders unless told.
_URDF_FLAGS = pybullet.URDF_USE_INERTIA_FROM_FILE | pybullet.URDF_USE_IMPLICIT_CYLINDER
_ROTOR_NAME = re.compile(r"rotor_(\d+)_(ccw|cw)$")


@dataclass(frozen=True)
class QuadrotorModel:
    """Rigid-body constants of one quadrotor, read from its URDF.

    Attributes:
        mass: kg.
        inertia: principal moments ``(3,)`` (Ixx, Iyy, Izz), kg m^2.
        rotor_xy: rotor positions in the body frame ``(4, 2)``, m.
        rotor_spin: ``(4,)``, +1 for a rotor turning counter-clockwise seen from above (its drag torque on
            the body points along -z), -1 for clockwise.
        collision_radius: radius of the collision cylinder, m.
    """

    mass: float
    inertia: np.ndarray
    rotor_xy: np.ndarray
    rotor_spin: np.ndarray
    collision_radius: float

    @classmethod
    def from_urdf(cls, path: Path = CF2X_URDF) -> QuadrotorModel:
        """Parse the one-link URDF: inertial mass and inertia, the ``rotor_<i>_<ccw|cw>`` visuals, the
        collision cylinder. Raises :class:`ConfigError` naming the file when one of them is missing."""
        links = ET.parse(path).getroot().findall("link")
        if len(links) != 1:
            raise ConfigError(f"{path}: expected one link (the rigid body), found {len(links)}")
        link = links[0]
        mass = link.find("inertial/mass")
        inertia = link.find("inertial/inertia")
        cylinder = link.find("collision/geometry/cylinder")
        if mass is None or inertia is None or cylinder is None:
            raise ConfigError(
                f"{path}: the link needs inertial/mass, inertial/inertia and a collision cylinder"
            )
        rotors: dict[int, tuple[float, float, float]] = {}
        for visual in link.findall("visual"):
            match = _ROTOR_NAME.match(visual.get("name", ""))
            if match is None:
                continue
            origin = visual.find("origin")
            x, y, _ = (
                float(v) for v in (origin.get("xyz", "0 0 0") if origin is not None else "0 0 0").split()
            )
            rotors[int(match.group(1))] = (x, y, 1.0 if match.group(2) == "ccw" else -1.0)
        if sorted(rotors) != [0, 1, 2, 3]:
            raise ConfigError(
                f"{path}: expected visuals rotor_0..rotor_3 (_ccw or _cw), found {sorted(rotors)}"
            )
        table = np.array([rotors[i] for i in range(4)])
        if table[:, 2].sum() != 0:
            raise ConfigError(f"{path}: two rotors must spin each way, spins are {table[:, 2].tolist()}")
        return cls(
            mass=float(mass.get("value")),
            inertia=np.array([float(inertia.get(k)) for k in ("ixx", "iyy", "izz")]),
            rotor_xy=table[:, :2],
            rotor_spin=table[:, 2],
            collision_radius=float(cylinder.get("radius")),
        )

    def wrench_matrix(self, thrust_coefficient: float, torque_coefficient: float) -> np.ndarray:
        """``(4, 4)`` map from squared rotor speeds (rpm^2) to the body wrench ``(thrust, tau_x, tau_y,
        tau_z)`` in N and N m: thrust ``kf rpm^2`` per rotor along body z, its moment about the centre of
        mass, and the drag torque ``km rpm^2`` against each rotor's spin."""
        x, y = self.rotor_xy[:, 0], self.rotor_xy[:, 1]
        kf, km = thrust_coefficient, torque_coefficient
        return np.stack([kf * np.ones(4), kf * y, -kf * x, -km * self.rotor_spin], axis=1)

    def mixer(self) -> np.ndarray:
        """``(4, 3)`` map from roll, pitch and yaw torque commands (PWM) to each rotor's PWM offset: +-half
        the roll command left and right, +-half the pitch command back and front, +-the yaw command on the
        rotors whose drag turns the body that way and against it (FACTS' gains assume this mixer)."""
        x, y = self.rotor_xy[:, 0], self.rotor_xy[:, 1]
        return np.stack([0.5 * np.sign(y), -0.5 * np.sign(x), -self.rotor_spin], axis=1)


def quaternion_to_matrix(quaternion: np.ndarray) -> np.ndarray:
    """Rotation matrices ``(N, 3, 3)`` (body to world) of unit quaternions ``(N, 4)`` in pybullet's
    ``(x, y, z, w)`` order."""
    q = quaternion
    outer = (q[:, :, None] * q[:, None, :]).reshape(-1, 16)
    return (outer @ _QUATERNION_OUTER_TO_MATRIX).reshape(-1, 3, 3)


def _rotation_quadratic_form() -> np.ndarray:
    """``(16, 9)`` map from the outer product ``q q^T`` (flattened) of a unit quaternion to its rotation
    matrix (flattened row-major). Each entry of R is a quadratic form in q (using x^2 + y^2 + z^2 + w^2 = 1
    for the diagonal), so one matrix product turns N quaternions into N matrices."""
    x, y, z, w = range(4)
    entries = (  # R_ij = sum of coefficient * q_a * q_b
        {(w, w): 1, (x, x): 1, (y, y): -1, (z, z): -1}, {(x, y): 2, (w, z): -2}, {(x, z): 2, (w, y): 2},
        {(x, y): 2, (w, z): 2}, {(w, w): 1, (x, x): -1, (y, y): 1, (z, z): -1}, {(y, z): 2, (w, x): -2},
        {(x, z): 2, (w, y): -2}, {(y, z): 2, (w, x): 2}, {(w, w): 1, (x, x): -1, (y, y): -1, (z, z): 1},
    )  # fmt: skip
    form = np.zeros((16, 9))
    for entry, terms in enumerate(entries):
        for (a, b), coefficient in terms.items():
            form[4 * a + b, entry] = coefficient
    return form


_QUATERNION_OUTER_TO_MATRIX = _rotation_quadratic_form()


def matrix_to_euler(rotation: np.ndarray) -> np.ndarray:
    """Z-Y-X Euler angles ``(N, 3)`` (roll, pitch, yaw) in rad of rotation matrices ``(N, 3, 3)``."""
    roll = np.arctan2(rotation[:, 2, 1], rotation[:, 2, 2])
    pitch = np.arcsin(np.clip(-rotation[:, 2, 0], -1.0, 1.0))
    yaw = np.arctan2(rotation[:, 1, 0], rotation[:, 0, 0])
    return np.stack([roll, pitch, yaw], axis=-1)


class AttitudeTarget(NamedTuple):
    """What the attitude loop tracks over one control period, for ``N`` drones.

    Attributes:
        thrust_vector: world-frame force ``(N, 3)`` the rotors should produce, N.
        desired: desired body-to-world rotation ``(N, 3, 3)``: body z along the thrust vector, yaw 0.
        error_and_collective: ``(N, 4, 9)`` linear map from a flattened current rotation ``R`` to the
            attitude error ``vee(R_d^T R - R^T R_d)`` (3 rows) and the thrust projected on the current body
            z (1 row), both linear in ``R`` while ``R_d`` and the thrust vector are held.
    """

    thrust_vector: np.ndarray
    desired: np.ndarray
    error_and_collective: np.ndarray


class CascadedPID:
    """The cascaded PID of FACTS section 3 for ``n`` drone slots, every quantity an array over the slots.

    Velocity command -> thrust vector (:meth:`attitude_target`, once per control period) -> attitude ->
    motor PWM -> rpm (:meth:`rotor_rpm`, every attitude period). Integrator states are kept per slot
    ``(n, ...)``; the methods take the flat indices ``(N,)`` of the slots that fly and arrays ``(N, ...)``
    of their state, so one call serves every drone of every world.

    The PWM stage is computed in rpm: ``rpm = scale * clip(pwm_thrust + mixer @ torque, pwm_min, pwm_max)
    + offset`` equals ``clip(rpm_thrust + scale * mixer @ torque, rpm(pwm_min), rpm(pwm_max))``.

    Args:
        config: gains and motor constants.
        model: the quadrotor's mass and rotor layout.
        n_slots: number of slots the integrators are kept for (worlds x drone slots).
    """

    def __init__(self, config: PybulletConfig, model: QuadrotorModel, n_slots: int) -> None:
        self.config = config
        self.model = model
        self.weight = model.mass * GRAVITY
        self.velocity_gain = np.array(config.velocity_gain)
        self.tan_max_tilt = math.tan(math.radians(config.max_tilt))
        self.negative_attitude_gain = -np.array(config.attitude_gain)
        self.negative_rate_gain = -np.array(config.attitude_rate_gain)
        self.attitude_integral_gain = np.array(config.attitude_integral_gain)
        self.attitude_integral_limit = np.array(config.attitude_integral_limit)
        scale, offset = config.pwm_to_rpm_scale, config.pwm_to_rpm_offset
        self.rpm_mixer_t = scale * model.mixer().T  # (3, 4): torque command (PWM) -> rotor rpm offsets
        self.rpm_min = scale * config.pwm_min + offset
        self.rpm_max = scale * config.pwm_max + offset
        self.rpm_per_sqrt_newton = 1.0 / math.sqrt(4.0 * config.thrust_coefficient)
        self.altitude_integral = np.zeros(n_slots)  # m s
        self.attitude_integral = np.zeros((n_slots, 3))  # rad s

    def reset(self, slots: np.ndarray) -> None:
        """Zero the integrators of the flat slot indices ``slots`` ``(k,)``."""
        self.altitude_integral[slots] = 0.0
        self.attitude_integral[slots] = 0.0

    def attitude_target(
        self,
        slots: np.ndarray,
        altitude: np.ndarray,
        velocity: np.ndarray,
        velocity_command: np.ndarray,
        altitude_target: float,
        dt: float,
    ) -> AttitudeTarget:
        """The outer loop: thrust vector and desired attitude for the next control period.

        Thrust vector, x and y: ``velocity_gain * (command - velocity)``; z: weight plus a PID on the
        altitude error (its rate term on the vertical velocity). The horizontal part is cut so the vector
        leans at most ``max_tilt`` from vertical: a large command change must neither tip the drone over
        nor spend the thrust that holds it up.

        Args:
            slots: flat slot indices ``(N,)``.
            altitude: ``(N,)`` m. velocity: world-frame ``(N, 3)`` m/s. velocity_command: ``(N, 2)`` m/s.
            altitude_target: m. dt: control period, s.
        """
        cfg = self.config
        error_z = altitude_target - altitude
        integral = self.altitude_integral[slots] + error_z * dt
        integral = np.clip(integral, -cfg.altitude_integral_limit, cfg.altitude_integral_limit)
        self.altitude_integral[slots] = integral
        force = np.empty((slots.size, 3))
        force[:, :2] = self.velocity_gain[:2] * (velocity_command - velocity[:, :2])
        force_z = (
            self.weight
            + cfg.altitude_gain * error_z
            + cfg.altitude_integral_gain * integral
            - self.velocity_gain[2] * velocity[:, 2]
        )
        force[:, 2] = np.maximum(force_z, 1e-6)  # never ask to fly upside down
        horizontal = np.sqrt(force[:, 0] ** 2 + force[:, 1] ** 2)
        force[:, :2] *= np.minimum(1.0, force[:, 2] * self.tan_max_tilt / np.maximum(horizontal, 1e-12))[
            :, None
        ]

        # Desired axes: z along the force, y = z x (1, 0, 0) normalised (yaw 0), x = y x z.
        z_d = force / np.sqrt((force * force).sum(-1))[:, None]
        y_d = np.stack([np.zeros(slots.size), z_d[:, 2], -z_d[:, 1]], axis=-1)
        y_d /= np.sqrt(z_d[:, 1] ** 2 + z_d[:, 2] ** 2)[:, None]
        x_d = np.stack(
            [y_d[:, 1] * z_d[:, 2] - y_d[:, 2] * z_d[:, 1], y_d[:, 2] * z_d[:, 0], -y_d[:, 1] * z_d[:, 0]],
            axis=-1,
        )
        desired = np.stack([x_d, y_d, z_d], axis=-1)  # columns are the desired body axes
        # With M = R_d^T R, M_ij = sum_c R_d[c, i] R[c, j]; R flattened row-major has R[c, j] at 3c + j.
        linear = np.zeros((slots.size, 4, 9))
        linear[:, 0, 1::3], linear[:, 0, 2::3] = desired[:, :, 2], -desired[:, :, 1]  # M21 - M12
        linear[:, 1, 2::3], linear[:, 1, 0::3] = desired[:, :, 0], -desired[:, :, 2]  # M02 - M20
        linear[:, 2, 0::3], linear[:, 2, 1::3] = desired[:, :, 1], -desired[:, :, 0]  # M10 - M01
        linear[:, 3, 2::3] = force  # force . (R e_z)
        return AttitudeTarget(force, desired, linear)

    def rotor_rpm(
        self,
        slots: np.ndarray,
        target: AttitudeTarget,
        rotation: np.ndarray,
        body_rates: np.ndarray,
        dt: float,
    ) -> np.ndarray:
        """The inner loop: rotor speeds ``(N, 4)`` in rpm that turn the body towards ``target``.

        Torque command (PWM) ``-P e - D omega + I integral(-e)`` with ``e = vee(R_d^T R - R^T R_d)``, each
        axis clipped to ``max_torque_pwm``; collective thrust from the thrust vector projected on the
        current body z; both mixed onto the rotors and clipped to the PWM range.

        Args:
            slots: flat slot indices ``(N,)``.
            target: from :meth:`attitude_target`.
            rotation: current body-to-world rotation ``(N, 3, 3)``.
            body_rates: body-frame angular velocity ``(N, 3)``, rad/s.
            dt: period over which the result is held, s.
        """
        cfg = self.config
        error_and_collective = np.matmul(target.error_and_collective, rotation.reshape(-1, 9, 1))[:, :, 0]
        error = error_and_collective[:, :3]
        integral = self.attitude_integral[slots] - error * dt
        # np.minimum/np.maximum: np.clip's Python wrapper costs more than the maths on a few drones.
        integral = np.minimum(
            np.maximum(integral, -self.attitude_integral_limit), self.attitude_integral_limit
        )
        self.attitude_integral[slots] = integral
        torque = (
            self.negative_attitude_gain * error
            + self.negative_rate_gain * body_rates
            + self.attitude_integral_gain * integral
        )
        torque = np.minimum(np.maximum(torque, -cfg.max_torque_pwm), cfg.max_torque_pwm)
        rpm_thrust = np.sqrt(np.maximum(error_and_collective[:, 3], 0.0)) * self.rpm_per_sqrt_newton
        rpm = rpm_thrust[:, None] + torque @ self.rpm_mixer_t
        return np.minimum(np.maximum(rpm, self.rpm_min), self.rpm_max)


class DroneCollisions(NamedTuple):
    """Drone-drone collisions of ``W`` worlds with ``D`` slots, seen two ways.

    Attributes:
        contact: ``(W, D, D)`` bool, symmetric: pybullet reported a contact point between the two bodies
            in any physics step of the last control step.
        proximity: ``(W, D, D)`` bool, symmetric: the centres are closer than ``min_distance`` now.
        min_distance: the threshold of ``proximity``, m.
    """

    contact: np.ndarray
    proximity: np.ndarray
    min_distance: float

    @property
    def any_contact(self) -> np.ndarray:
        """``(W,)`` bool, a world had a contact between two drones."""
        return self.contact.any(axis=(1, 2))

    @property
    def any_proximity(self) -> np.ndarray:
        """``(W,)`` bool, two drones of a world are closer than ``min_distance``."""
        return self.proximity.any(axis=(1, 2))


def _whole_ratio(numerator: float, denominator: float) -> int | None:
    """``numerator / denominator`` when it is a whole number >= 1, else None."""
    ratio = numerator / denominator
    whole = round(ratio)
    return whole if whole >= 1 and abs(ratio - whole) < 1e-9 * max(1.0, ratio) else None


class PybulletDrones(DroneBackend):
    """Crazyflie 2.x rigid bodies in ``W`` pybullet worlds of ``D`` drone slots behind the velocity interface.

    Each control step: the outer loop turns the commands of all flying drones into thrust vectors. Then, for
    each physics step: every ``physics_hz / attitude_hz`` steps the attitude loop sets the rotor speeds from
    the bodies' current attitude; the rotors' resultant thrust and torque are applied to each body; each
    world is stepped and its drone-drone contacts recorded.

    Args:
        config: drone limits (top speed, target altitude).
        n_worlds: ``W``, one pybullet client each.
        n_slots: ``D`` drone slots per world.
        dt: control period, s.
        physics_hz: rigid-body step rate; ``physics_hz * dt`` must be whole.
        pybullet_config: gains, motor constants, attitude-loop rate and the GUI flag.
        urdf: the quadrotor model file.

    Raises:
        ConfigError: the rates are not whole multiples of each other, or ``gui`` is set without a display.
    """

    def __init__(
        self,
        config: DroneConfig,
        n_worlds: int,
        n_slots: int,
        dt: float,
        physics_hz: float = 240.0,
        pybullet_config: PybulletConfig | None = None,
        urdf: Path = CF2X_URDF,
    ) -> None:
        super().__init__(config, n_worlds, n_slots, dt)
        self.pybullet_config = cfg = pybullet_config if pybullet_config is not None else PybulletConfig()
        substeps = _whole_ratio(physics_hz * dt, 1.0)
        if substeps is None:
            raise ConfigError(
                f"env.physics_hz={physics_hz!r} is out of range: allowed a whole multiple of the control "
                f"rate ({1.0 / dt:g} Hz)"
            )
        attitude_substeps = _whole_ratio(physics_hz, cfg.attitude_hz)
        if attitude_substeps is None or substeps % attitude_substeps:
            raise ConfigError(
                f"env.pybullet.attitude_hz={cfg.attitude_hz!r} is out of range: allowed a rate that "
                f"divides env.physics_hz ({physics_hz:g} Hz) and is a whole multiple of the control rate "
                f"({1.0 / dt:g} Hz)"
            )
        self.physics_substeps = substeps
        self.attitude_substeps = attitude_substeps
        self.physics_dt = 1.0 / physics_hz
        self.urdf = Path(urdf)
        self.model = QuadrotorModel.from_urdf(self.urdf)
        self._wrench = self.model.wrench_matrix(cfg.thrust_coefficient, cfg.torque_coefficient)
        self.controller = CascadedPID(cfg, self.model, n_worlds * n_slots)

        # Without an X display pybullet's GUI ends the whole process (a C exit), so check before connecting.
        if cfg.gui and sys.platform.startswith("linux") and not os.environ.get("DISPLAY"):
            raise ConfigError(
                "env.pybullet.gui=True needs a display, and DISPLAY is not set: allowed gui=true only on a "
                "machine with a screen (or X forwarding); set env.pybullet.gui=false"
            )
        self.clients: list[int] = []
        for world in range(n_worlds):
            mode = pybullet.GUI if (cfg.gui and world == 0) else pybullet.DIRECT
            self.clients.append(pybullet.connect(mode))
        self._floors = [-1] * n_worlds  # pybullet body id of each world's ground plane
        self._bodies = np.full((n_worlds, n_slots), -1, dtype=np.int64)  # pybullet body id per slot
        self._slot_of_body: list[dict[int, int]] = [{} for _ in range(n_worlds)]
        self._mask = np.zeros((n_worlds, n_slots), dtype=bool)
        self._floor_contact = np.zeros((n_worlds, n_slots), dtype=bool)
        # State of every slot; inactive slots hold zeros.
        self._pos3 = np.zeros((n_worlds, n_slots, 3))
        self._vel3 = np.zeros((n_worlds, n_slots, 3))
        self._euler = np.zeros((n_worlds, n_slots, 3))
        self._body_rates = np.zeros((n_worlds, n_slots, 3))
        self._contact = np.zeros((n_worlds, n_slots, n_slots), dtype=bool)
        # The flying drones as flat arrays (N, ...), in the order of self._flying: (body id, client id).
        self._flying: list[tuple[int, int]] = []
        self._world_idx = np.zeros(0, dtype=np.int64)
        self._slot_idx = np.zeros(0, dtype=np.int64)
        self._flat_idx = np.zeros(0, dtype=np.int64)
        self._rotation = np.zeros((0, 3, 3))
        self._flat_vel = np.zeros((0, 3))
        self._flat_rates = np.zeros((0, 3))
        for world in range(n_worlds):
            self._build_world(world, np.zeros((0, 3)), np.zeros(0, dtype=np.int64))

    @classmethod
    def from_env(cls, env: EnvConfig, n_worlds: int, n_slots: int) -> PybulletDrones:
        """The backend for an :class:`EnvConfig` (``env.backend=pybullet``)."""
        return cls(env.drone, n_worlds, n_slots, env.dt, env.physics_hz, env.pybullet)

    # -- lifecycle --------------------------------------------------------------------------------------
    def _build_world(self, world: int, positions: np.ndarray, slots: np.ndarray) -> None:
        """Start a world afresh: a ground plane and one body per flying slot at ``positions`` ``(k, 3)``, m.

        A fresh simulation per episode keeps an episode's physics independent of the episodes before it.
        """
        client = self.clients[world]
        pybullet.resetSimulation(physicsClientId=client)
        pybullet.setGravity(0.0, 0.0, -GRAVITY, physicsClientId=client)
        pybullet.setTimeStep(self.physics_dt, physicsClientId=client)
        pybullet.setPhysicsEngineParameter(deterministicOverlappingPairs=1, physicsClientId=client)
        plane = pybullet.createCollisionShape(pybullet.GEOM_PLANE, physicsClientId=client)
        self._floors[world] = floor = pybullet.createMultiBody(0.0, plane, physicsClientId=client)
        self._bodies[world] = -1
        self._slot_of_body[world] = {}
        self._floor_contact[world] = False
        for slot, position in zip(slots.tolist(), positions.tolist(), strict=True):
            body = pybullet.loadURDF(str(self.urdf), position, flags=_URDF_FLAGS, physicsClientId=client)
            # pybullet damps every body's velocity by default; the air here has no drag.
            pybullet.changeDynamics(body, -1, linearDamping=0.0, angularDamping=0.0, physicsClientId=client)
            # The floor's contact pair costs more than the rest of a physics step: it is enabled only for
            # drones flying low (see _update_floor_contacts).
            pybullet.setCollisionFilterPair(floor, body, -1, -1, 0, physicsClientId=client)
            self._bodies[world, slot] = body
            self._slot_of_body[world][body] = slot

    def _index_flying(self) -> None:
        worlds, slots = np.nonzero(self._mask)
        self._world_idx, self._slot_idx = worlds, slots
        self._flat_idx = worlds * self.n_slots + slots
        self._flying = [
            (int(self._bodies[w, s]), self.clients[w]) for w, s in zip(worlds, slots, strict=True)
        ]

    def reset(
        self,
        worlds: np.ndarray,
        positions: np.ndarray,
        mask: np.ndarray,
        altitude: float | np.ndarray | None = None,
    ) -> None:
        """Place the drones of the given worlds at rest, level, yaw 0; their integrators start at zero.

        Args:
            worlds: indices of the worlds to reset, ``(k,)``.
            positions: planar spawn positions ``(k, D, 2)``, m.
            mask: ``(k, D)`` bool, True for the drones that fly.
            altitude: spawn altitude, a scalar or ``(k, D)``, m; default the target ``config.altitude``.
        """
        worlds = np.asarray(worlds, dtype=np.int64).reshape(-1)
        positions = np.asarray(positions, dtype=float)
        mask = np.asarray(mask, dtype=bool)
        spawn_z = np.broadcast_to(self.config.altitude if altitude is None else altitude, mask.shape)
        for row, world in enumerate(worlds.tolist()):
            slots = np.flatnonzero(mask[row])
            self._build_world(world, np.column_stack([positions[row, slots], spawn_z[row, slots]]), slots)
        self._mask[worlds] = mask
        self.controller.reset((worlds[:, None] * self.n_slots + np.arange(self.n_slots)).reshape(-1))
        self._contact[worlds] = False
        for array in (self._pos3, self._vel3, self._euler, self._body_rates):
            array[worlds] = 0.0
        self._index_flying()
        self._read_state()

    def close(self) -> None:
        """Disconnect every pybullet client (idempotent)."""
        for client in getattr(self, "clients", []):
            if pybullet.isConnected(client):
                pybullet.disconnect(physicsClientId=client)
        self.clients = []

    def __del__(self) -> None:
        try:
            self.close()
        except Exception:  # noqa: BLE001 - at interpreter exit pybullet may already be gone
            pass

    # -- stepping ---------------------------------------------------------------------------------------
    def step(self, velocity_command: np.ndarray) -> None:
        """Advance every world one control period under a planar velocity command ``(W, D, 2)`` in m/s.

        Commands faster than ``max_speed`` are scaled down to it; inactive slots are ignored.
        """
        self._contact[:] = False
        command = clip_speed(np.asarray(velocity_command, dtype=float), self.config.max_speed)
        target = self.controller.attitude_target(
            self._flat_idx,
            self._pos3[self._world_idx, self._slot_idx, 2],
            self._flat_vel,
            command[self._world_idx, self._slot_idx],
            self.config.altitude,
            self.dt,
        )
        attitude_dt = self.physics_dt * self.attitude_substeps
        # Hot loop: pybullet functions bound once and called with positional arguments (cheaper to parse).
        apply_force, apply_torque = pybullet.applyExternalForce, pybullet.applyExternalTorque
        step_simulation, link_frame, origin = pybullet.stepSimulation, pybullet.LINK_FRAME, (0.0, 0.0, 0.0)
        wrench: list[list[float]] = []
        for substep in range(self.physics_substeps):
            if substep % self.attitude_substeps == 0:
                if substep:
                    self._read_state(attitude_only=True)
                rpm = self.controller.rotor_rpm(
                    self._flat_idx, target, self._rotation, self._flat_rates, attitude_dt
                )
                wrench = ((rpm * rpm) @ self._wrench).tolist()  # (N, 4): thrust, body torque x, y, z
            for (body, client), (thrust, tau_x, tau_y, tau_z) in zip(self._flying, wrench, strict=True):
                apply_force(body, -1, (0.0, 0.0, thrust), origin, link_frame, client)
                apply_torque(body, -1, (tau_x, tau_y, tau_z), link_frame, client)
            for world, client in enumerate(self.clients):
                step_simulation(client)
                self._record_contacts(world, client)
        self._read_state()

    def _record_contacts(self, world: int, client: int) -> None:
        contacts = pybullet.getContactPoints(physicsClientId=client)
        if not contacts:
            return
        slot_of_body = self._slot_of_body[world]
        for point in contacts:  # (flag, body A, body B, ...)
            a, b = slot_of_body.get(point[1]), slot_of_body.get(point[2])
            if a is not None and b is not None:
                self._contact[world, a, b] = self._contact[world, b, a] = True

    def _read_state(self, attitude_only: bool = False) -> None:
        """Read every flying body's pose and velocity from pybullet (two calls per body).

        Always refreshes the flat rotations, velocities and body rates the controller uses; unless
        ``attitude_only``, also the ``(W, D, ...)`` arrays behind the public views and the floor contacts.
        """
        if not self._flying:
            self._rotation, self._flat_vel, self._flat_rates = (
                np.zeros((0, 3, 3)),
                np.zeros((0, 3)),
                np.zeros((0, 3)),
            )
            return
        get_pose, get_velocity = pybullet.getBasePositionAndOrientation, pybullet.getBaseVelocity
        rows = []
        for body, client in self._flying:
            position, quaternion = get_pose(body, client)
            linear, angular = get_velocity(body, client)
            rows.append(position + quaternion + linear + angular)
        state = np.array(rows)  # (N, 13): position, quaternion (x, y, z, w), linear, angular velocity (world)
        rotation = quaternion_to_matrix(state[:, 3:7])
        self._rotation = rotation
        self._flat_vel = state[:, 7:10]
        # Body rates R^T omega: what a gyro measures and the attitude loop damps.
        self._flat_rates = np.einsum("nji,nj->ni", rotation, state[:, 10:13])
        if attitude_only:
            return
        w, s = self._world_idx, self._slot_idx
        self._pos3[w, s] = state[:, 0:3]
        self._vel3[w, s] = self._flat_vel
        self._euler[w, s] = matrix_to_euler(rotation)
        self._body_rates[w, s] = self._flat_rates
        self._update_floor_contacts()

    def _update_floor_contacts(self) -> None:
        """Enable the floor's contact with the drones below :data:`FLOOR_CONTACT_ALTITUDE`, disable it above.

        At the control rate a drone falls far less than that height between two checks (8 m/s would be
        needed), so no drone passes through the floor.
        """
        low = self._mask & (self._pos3[..., 2] < FLOOR_CONTACT_ALTITUDE)
        changed = np.argwhere(low != self._floor_contact)
        for world, slot in changed.tolist():
            pybullet.setCollisionFilterPair(
                self._floors[world],
                int(self._bodies[world, slot]),
                -1,
                -1,
                int(low[world, slot]),
                physicsClientId=self.clients[world],
            )
        self._floor_contact = low

    # -- views ------------------------------------------------------------------------------------------
    @property
    def position(self) -> np.ndarray:
        """Planar positions ``(W, D, 2)``, m (zeros in inactive slots)."""
        return self._pos3[..., :2]

    @property
    def velocity(self) -> np.ndarray:
        """Planar velocities ``(W, D, 2)``, m/s."""
        return self._vel3[..., :2]

    @property
    def position_3d(self) -> np.ndarray:
        """Positions ``(W, D, 3)``, m; z is the altitude above the floor."""
        return self._pos3

    @property
    def mask(self) -> np.ndarray:
        return self._mask

    @property
    def bodies(self) -> np.ndarray:
        """``(W, D)`` pybullet body id of each slot in its world's client (:attr:`clients`), -1 if it does
        not fly."""
        return self._bodies

    def own_state(self) -> np.ndarray:
        """The paper's own state ``(W, D, 10)``: altitude (m), roll, pitch, yaw (rad), world-frame velocity
        (m/s), body-frame angular velocity (roll, pitch, yaw rates, rad/s); zeros in inactive slots."""
        state = np.empty((self.n_worlds, self.n_slots, OWN_STATE_SIZE))
        state[..., 0] = self._pos3[..., 2]
        state[..., 1:4] = self._euler
        state[..., 4:7] = self._vel3
        state[..., 7:10] = self._body_rates
        return state * self._mask[..., None]

    def collisions(self, min_distance: float = COLLISION_DISTANCE) -> DroneCollisions:
        """Drone-drone collisions of every world: pybullet contact points during the last control step, and
        centre distances under ``min_distance`` (m) now. Inactive slots never collide."""
        delta = self._pos3[:, :, None, :] - self._pos3[:, None, :, :]
        close = (delta * delta).sum(-1) < min_distance * min_distance
        close &= self._mask[:, :, None] & self._mask[:, None, :] & ~np.eye(self.n_slots, dtype=bool)
        return DroneCollisions(contact=self._contact.copy(), proximity=close, min_distance=min_distance)


# -- the kinematic backend fitted to this closed loop ----------------------------------------------------
class KinematicFit(NamedTuple):
    """The kinematic backend's response fitted to the pybullet closed loop.

    Attributes:
        time_constant: s, ``DroneConfig.time_constant``.
        max_acceleration: m/s^2, ``DroneConfig.max_acceleration``.
        position_rms: m, planar position RMS between the backends over the fitting flights.
        velocity_rms: m/s, planar velocity RMS between the backends over the fitting flights.
    """

    time_constant: float
    max_acceleration: float
    position_rms: float
    velocity_rms: float


def turning_commands(
    duration: float, dt: float, n_drones: int, seed: int, max_speed: float = 2.5
) -> np.ndarray:
    """Piecewise-constant velocity commands ``(T, n_drones, 2)`` in m/s, like a herder's: every 1 to 3 s
    a new speed in ``[0.2, 1] * max_speed`` and a turn of up to 135 degrees either way."""
    rng = np.random.default_rng(seed)
    steps = round(duration / dt)
    commands = np.zeros((steps, n_drones, 2))
    for drone in range(n_drones):
        heading, step = rng.uniform(-math.pi, math.pi), 0
        while step < steps:
            length = round(rng.uniform(1.0, 3.0) / dt)
            speed = rng.uniform(0.2, 1.0) * max_speed
            heading += math.radians(rng.uniform(-135.0, 135.0))
            commands[step : step + length, drone] = speed * math.cos(heading), speed * math.sin(heading)
            step += length
    return commands


def fly(
    backend: DroneBackend, commands: np.ndarray, start: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Reset every world of ``backend`` with all slots flying and follow ``commands`` ``(T, W, D, 2)``.

    Args:
        backend: any drone backend.
        commands: planar velocity commands per control step, m/s.
        start: spawn positions ``(W, D, 2)``, m; default all at the origin.

    Returns:
        Planar positions and velocities after each step, both ``(T, W, D, 2)``.
    """
    steps, n_worlds, n_slots, _ = commands.shape
    start = np.zeros((n_worlds, n_slots, 2)) if start is None else start
    backend.reset(np.arange(n_worlds), start, np.ones((n_worlds, n_slots), dtype=bool))
    positions, velocities = np.empty_like(commands), np.empty_like(commands)
    for step in range(steps):
        backend.step(commands[step])
        positions[step], velocities[step] = backend.position, backend.velocity
    return positions, velocities


def fit_kinematic_response(
    env: EnvConfig | None = None, n_drones: int = 12, duration: float = 20.0, seed: int = 0
) -> KinematicFit:
    """Fit ``time_constant`` and ``max_acceleration`` of the kinematic backend to the pybullet closed loop.

    ``n_drones`` pybullet drones (one per world, so they cannot meet) fly :func:`turning_commands`;
    the kinematic backend flies the same commands, and Nelder-Mead minimises the mean squared planar
    position difference over all drones and steps. Position, not velocity, is the criterion: it is what
    herding and the agreement test depend on, and it weighs each lag by the offset it leaves behind.
    ``time_constant`` is kept >= the control period, below which the kinematic Euler step rings. The
    search starts from the best point of a coarse grid, so it does not depend on the current defaults.
    Deterministic: same arguments, same result. This is the script behind the defaults in
    ``DroneConfig`` and ``conf/env/default.yaml``; run ``python -m herdctl.world.pybullet_drones``.
    """
    from scipy.optimize import minimize

    env = EnvConfig(backend="pybullet") if env is None else env
    commands = turning_commands(duration, env.dt, n_drones, seed, env.drone.max_speed)[:, :, None, :]
    rigid = PybulletDrones.from_env(env, n_drones, 1)
    try:
        rigid_pos, rigid_vel = fly(rigid, commands)
    finally:
        rigid.close()

    def kinematic(params: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        drone = dataclasses.replace(env.drone, time_constant=params[0], max_acceleration=params[1])
        return fly(KinematicDrones(drone, n_drones, 1, env.dt), commands)

    def mean_square_offset(params: np.ndarray) -> float:
        return float(((kinematic(params)[0] - rigid_pos) ** 2).sum(-1).mean())

    # The objective has more than one basin (one at the time-constant bound): start from the best point
    # of a coarse log grid, so the result does not depend on the current defaults.
    grid = [
        np.array([tau, acc]) for tau in np.geomspace(env.dt, 1.0, 7) for acc in np.geomspace(1.0, 10.0, 7)
    ]
    start = min(grid, key=mean_square_offset)
    result = minimize(
        mean_square_offset,
        x0=start,
        method="Nelder-Mead",
        bounds=[(env.dt, 2.0), (0.5, 50.0)],
        options={"xatol": 1e-4, "fatol": 1e-8},
    )
    pos, vel = kinematic(result.x)
    return KinematicFit(
        time_constant=float(result.x[0]),
        max_acceleration=float(result.x[1]),
        position_rms=float(np.sqrt(((pos - rigid_pos) ** 2).sum(-1).mean())),
        velocity_rms=float(np.sqrt(((vel - rigid_vel) ** 2).sum(-1).mean())),
    )


if __name__ == "__main__":
    fit = fit_kinematic_response()
    print(
        f"env.drone.time_constant: {fit.time_constant:.3f}  # s\n"
        f"env.drone.max_acceleration: {fit.max_acceleration:.2f}  # m/s^2\n"
        f"(over the fitting flights: position RMS {fit.position_rms:.3f} m, "
        f"velocity RMS {fit.velocity_rms:.3f} m/s)"
    )
