"""Rigid-body quadrotor drones in pybullet: ``env.backend=pybullet`` (docs/facts.md section 3).

Card:
    bodies: one Crazyflie 2.x per flying drone slot, from ``assets/cf2x.urdf`` (mass, inertia, rotor layout
        and collision cylinder are read from that file); inactive slots have no body.
    worlds: one pybullet client per world, DIRECT mode; ``env.pybullet.gui`` shows world 0 in a window.
    timing: ``physics_hz / control_hz`` physics steps per control step (240/60 Hz by default); the
        attitude loop runs at ``env.pybullet.attitude_hz`` (120 Hz by default: at 60 Hz DSLPIDControl's
        attitude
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

import os
import sys
from pathlib import Path
from typing import NamedTuple

import numpy as np
import pybullet

from herdctl.config.schema import DroneConfig, EnvConfig, PybulletConfig
from herdctl.errors import ConfigError
from herdctl.metrics import COLLISION_DISTANCE
from herdctl.world.drones import GRAVITY, OWN_STATE_SIZE, DroneBackend, clip_speed
from herdctl.world.pybullet.model import CF2X_URDF, QuadrotorModel, matrix_to_euler, quaternion_to_matrix
from herdctl.world.pybullet.pid import CascadedPID

# The floor touches drones below this altitude only (its contact pairs would dominate the physics step).
FLOOR_CONTACT_ALTITUDE = 0.15  # m

# pybullet's URDF loader recomputes inertia from the collision shape and meshes cylinders unless told.
_URDF_FLAGS = pybullet.URDF_USE_INERTIA_FROM_FILE | pybullet.URDF_USE_IMPLICIT_CYLINDER


class DroneCollisions(NamedTuple):
    """Drone-drone collisions of ``W`` worlds with ``D`` slots, seen two ways.

    :param contact: ``(W, D, D)`` bool, symmetric: pybullet reported a contact point between the two bodies
        in any physics step of the last control step.
    :param proximity: ``(W, D, D)`` bool, symmetric: the centres are closer than ``min_distance`` now.
    :param min_distance: the threshold of ``proximity``, m.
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

    :param config: drone limits (top speed, target altitude).
    :param n_worlds: ``W``, one pybullet client each.
    :param n_slots: ``D`` drone slots per world.
    :param dt: control period, s.
    :param physics_hz: rigid-body step rate; ``physics_hz * dt`` must be whole.
    :param pybullet_config: gains, motor constants, attitude-loop rate and the GUI flag.
    :param urdf: the quadrotor model file.

    :raises ConfigError: the rates are not whole multiples of each other, or ``gui`` is set without a display.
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

        :param worlds: indices of the worlds to reset, ``(k,)``.
        :param positions: planar spawn positions ``(k, D, 2)``, m.
        :param mask: ``(k, D)`` bool, True for the drones that fly.
        :param altitude: spawn altitude, a scalar or ``(k, D)``, m; default the target ``config.altitude``.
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
