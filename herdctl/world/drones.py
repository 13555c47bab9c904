"""Drone backends behind one interface: a velocity command in, positions and the paper's own state out.

Arrays are batched over worlds and fixed-size over drone slots: ``(W, D, ...)`` with ``D`` the maximum
drone count and a ``(W, D)`` bool mask for the drones that fly this episode. Inactive slots hold zeros.
"""

from __future__ import annotations

import abc

import numpy as np

from herdctl.config.schema import DroneConfig
from herdctl.errors import HerdctlError

GRAVITY = 9.81  # m/s^2

# The paper's 10-value own state (section 3.6), in this order.
OWN_STATE_FIELDS: tuple[str, ...] = (
    "altitude",
    "roll",
    "pitch",
    "yaw",
    "vel_x",
    "vel_y",
    "vel_z",
    "rate_roll",
    "rate_pitch",
    "rate_yaw",
)
OWN_STATE_SIZE = len(OWN_STATE_FIELDS)


class StateNotRestorable(HerdctlError):
    """A backend whose physics state cannot be captured and restored exactly (pybullet's bodies)."""


class DroneBackend(abc.ABC):
    """Contract of a drone backend over ``W`` worlds with ``D`` drone slots each.

    A backend is reset with spawn positions and a mask, then stepped with planar velocity commands at the
    control rate. It keeps its own physics (kinematic, rigid body, ...); the world reads back planar
    positions and velocities for the cattle and the 10-value own state for observations.
    """

    def __init__(self, config: DroneConfig, n_worlds: int, n_slots: int, dt: float) -> None:
        self.config = config
        self.n_worlds = n_worlds
        self.n_slots = n_slots
        self.dt = dt

    @abc.abstractmethod
    def reset(self, worlds: np.ndarray, positions: np.ndarray, mask: np.ndarray) -> None:
        """Place the drones of the given worlds.

        :param worlds: indices of the worlds to reset, ``(k,)``.
        :param positions: planar spawn positions ``(k, D, 2)``, m.
        :param mask: ``(k, D)`` bool, True for the drones that fly.
        """

    @abc.abstractmethod
    def step(self, velocity_command: np.ndarray) -> None:
        """Advance every world one control period under a planar velocity command ``(W, D, 2)`` in m/s.
        Commands faster than ``max_speed`` are scaled down to it; inactive slots are ignored."""

    @property
    @abc.abstractmethod
    def position(self) -> np.ndarray:
        """Planar positions ``(W, D, 2)``, m."""

    @property
    @abc.abstractmethod
    def velocity(self) -> np.ndarray:
        """Planar velocities ``(W, D, 2)``, m/s."""

    @abc.abstractmethod
    def own_state(self) -> np.ndarray:
        """The paper's own state ``(W, D, 10)``, ordered as :data:`OWN_STATE_FIELDS` (m, rad, m/s, rad/s)."""

    @property
    @abc.abstractmethod
    def mask(self) -> np.ndarray:
        """``(W, D)`` bool, True for the drones that fly."""

    def close(self) -> None:
        """Release resources (physics clients); the kinematic backend holds none."""

    def get_state(self) -> dict[str, np.ndarray]:
        """Every array that decides how the drones fly on, each ``(W, ...)``, copied (checkpoints).

        :raises StateNotRestorable: for a backend whose state lives outside NumPy (a physics engine).
        """
        raise StateNotRestorable(
            f"the {type(self).__name__} drone backend cannot capture its physics state exactly "
            "(a checkpoint keeps the episode counters, and the episodes in progress restart)"
        )

    def set_state(self, state: dict[str, np.ndarray]) -> None:
        """Restore what :meth:`get_state` returned."""
        raise StateNotRestorable(f"the {type(self).__name__} drone backend cannot restore a physics state")


def clip_speed(command: np.ndarray, max_speed: float) -> np.ndarray:
    """Scale planar vectors ``(..., 2)`` down to at most ``max_speed`` in norm, keeping their direction."""
    speed = np.sqrt((command * command).sum(-1, keepdims=True))
    return command * np.minimum(1.0, max_speed / np.maximum(speed, 1e-12))


class KinematicDrones(DroneBackend):
    """Point-mass drones with a first-order velocity response and a bounded horizontal acceleration.

    ``dv/dt = (v_cmd - v) / time_constant``, with ``|dv/dt| <= max_acceleration``, altitude held. Roll and
    pitch are those a quadrotor would need for the commanded acceleration (thrust along ``(a_x, a_y, g)``),
    rates are their finite differences, and yaw is held at 0, so the state looks like a real flight.
    """

    def __init__(self, config: DroneConfig, n_worlds: int, n_slots: int, dt: float) -> None:
        super().__init__(config, n_worlds, n_slots, dt)
        self._pos = np.zeros((n_worlds, n_slots, 2))
        self._vel = np.zeros((n_worlds, n_slots, 2))
        self._roll_pitch = np.zeros((n_worlds, n_slots, 2))
        self._rates = np.zeros((n_worlds, n_slots, 2))
        self._mask = np.zeros((n_worlds, n_slots), dtype=bool)

    def reset(self, worlds: np.ndarray, positions: np.ndarray, mask: np.ndarray) -> None:
        self._mask[worlds] = mask
        self._pos[worlds] = np.where(mask[..., None], positions, 0.0)
        self._vel[worlds] = 0.0
        self._roll_pitch[worlds] = 0.0
        self._rates[worlds] = 0.0

    def step(self, velocity_command: np.ndarray) -> None:
        cfg = self.config
        target = clip_speed(velocity_command, cfg.max_speed)
        acc = clip_speed((target - self._vel) / cfg.time_constant, cfg.max_acceleration)
        acc *= self._mask[..., None]
        self._vel += acc * self.dt
        self._pos += self._vel * self.dt
        # Thrust along (a_x, a_y, g): pitch tilts it towards +x, roll towards -y (z up, yaw 0).
        roll = np.arctan2(-acc[..., 1], np.sqrt(acc[..., 0] ** 2 + GRAVITY**2))
        pitch = np.arctan2(acc[..., 0], GRAVITY)
        roll_pitch = np.stack([roll, pitch], axis=-1)
        self._rates = (roll_pitch - self._roll_pitch) / self.dt
        self._roll_pitch = roll_pitch

    @property
    def position(self) -> np.ndarray:
        return self._pos

    @property
    def velocity(self) -> np.ndarray:
        return self._vel

    @property
    def mask(self) -> np.ndarray:
        return self._mask

    _STATE = ("_pos", "_vel", "_roll_pitch", "_rates", "_mask")

    def get_state(self) -> dict[str, np.ndarray]:
        return {name.lstrip("_"): getattr(self, name).copy() for name in self._STATE}

    def set_state(self, state: dict[str, np.ndarray]) -> None:
        for name in self._STATE:
            current = getattr(self, name)
            value = np.asarray(state[name.lstrip("_")], dtype=current.dtype)
            if value.shape != current.shape:
                raise ValueError(
                    f"drone state {name.lstrip('_')} has shape {value.shape}: expected {current.shape}"
                )
            current[...] = value

    def own_state(self) -> np.ndarray:
        state = np.zeros((self.n_worlds, self.n_slots, OWN_STATE_SIZE))
        state[..., 0] = self.config.altitude
        state[..., 1:3] = self._roll_pitch
        state[..., 4:6] = self._vel
        state[..., 7:9] = self._rates
        return state * self._mask[..., None]
