"""The step's geometry, the actor's observation (paper eq. 8) and the critic's global state, batched.

Everything is computed for ``W`` worlds and ``D`` drone slots at once from the world's arrays; there is no
loop over drones. :func:`geometry` finds each drone's nearest drones and cows once per step, and both the
observation and the rewards read it. Layouts (offsets, lengths, normalisation) are in
:mod:`herdctl.env.layout`; this module writes through them.
"""

from __future__ import annotations

from types import ModuleType
from typing import NamedTuple

import numpy as np

from herdctl.config.schema import WorldConfig
from herdctl.env.config import ObservationConfig
from herdctl.env.layout import Layout


class Geometry(NamedTuple):
    """What a step's observation and rewards need to know about distances.

    :param neighbour_dx, neighbour_dy: ``(W, D, K)`` the ``K`` nearest other active drones, nearest first,
        relative to each drone (``p_j - p_i``), m; 0 where fewer exist.
    :param neighbour_distance: ``(W, D, K)`` their distances, m; inf where absent.
    :param neighbour_valid: ``(W, D, K)`` bool, False where absent.
    :param neighbour_index: ``(W, D, K)`` the neighbours' drone slots; 0 where absent.
    :param cow_dx, cow_dy: ``(W, D, M)`` the ``M`` nearest cows, nearest first, relative to each drone, m.
    :param cow_distance: ``(W, D, M)`` their distances, m.
    :param drone_centroid: ``(W, 2)`` centroid of the active drones, m.
    :param herd_centroid: ``(W, 2)`` centroid of the herd, m.
    :param centroid_distance: ``(W,)`` distance between the two, m.
    """

    neighbour_dx: np.ndarray
    neighbour_dy: np.ndarray
    neighbour_distance: np.ndarray
    neighbour_valid: np.ndarray
    neighbour_index: np.ndarray
    cow_dx: np.ndarray
    cow_dy: np.ndarray
    cow_distance: np.ndarray
    drone_centroid: np.ndarray
    herd_centroid: np.ndarray
    centroid_distance: np.ndarray

    @property
    def neighbour_xy(self) -> np.ndarray:
        """``(W, D, K, 2)`` the neighbour vectors, m."""
        return np.stack((self.neighbour_dx, self.neighbour_dy), axis=-1)

    @property
    def cow_xy(self) -> np.ndarray:
        """``(W, D, M, 2)`` the cow vectors, m."""
        return np.stack((self.cow_dx, self.cow_dy), axis=-1)


def _kernel() -> ModuleType:
    """:mod:`herdctl.world.step_kernel`, imported on first use (importing numba takes about 0.8 s)."""
    from herdctl.world import step_kernel

    return step_kernel


def geometry(
    drone_pos: np.ndarray,
    drone_mask: np.ndarray,
    cattle_pos: np.ndarray,
    k_drones: int,
    k_cows: int,
) -> Geometry:
    """Nearest drones and cows of every drone, and both centroids.

    :param drone_pos: ``(W, D, 2)`` drone positions, m.
    :param drone_mask: ``(W, D)`` bool, the drones that fly.
    :param cattle_pos: ``(W, n, 2)`` cow positions, m.
    :param k_drones: neighbours to keep, ``>= 1`` (beyond the ``D - 1`` other slots they are absent).
    :param k_cows: cows to keep, ``1 <= k_cows <= n``.
    """
    worlds, slots, _ = drone_pos.shape
    n = cattle_pos.shape[1]
    x = drone_pos[..., 0]
    y = drone_pos[..., 1]
    # More neighbour slots than other drones: absent columns pad each row (inf, never valid).
    cols = slots if k_drones < slots else k_drones + 1
    drone_bits = max(1, (cols - 1).bit_length())
    cow_bits = max(1, (n - 1).bit_length())
    pos = np.ascontiguousarray(drone_pos, dtype=float)
    mask = np.ascontiguousarray(drone_mask, dtype=bool)
    cows = np.ascontiguousarray(cattle_pos, dtype=float)
    # Each squared distance's IEEE bits sort as integers in the order of the values (non-negative floats,
    # inf included); the column packed into the low mantissa bits (a relative change below 1e-14) makes one
    # integer sort order both, ties by column: twice as fast as argsort on these short rows, and the same
    # order on every machine. The keys come from one compiled pass, NumPy's sort orders them.
    drone_keys, cow_keys = _kernel().nearest_keys(pos, mask, cows, cols, drone_bits, cow_bits)
    drone_keys.sort(axis=-1)
    cow_keys.sort(axis=-1)
    ndx, ndy, nd, valid, index, cdx, cdy, cd = _kernel().nearest_vectors(
        pos, mask, cows, drone_keys, cow_keys, drone_bits, cow_bits, k_drones, k_cows
    )

    count = np.maximum(drone_mask.sum(1), 1)
    drone_centroid = np.stack(((x * drone_mask).sum(1) / count, (y * drone_mask).sum(1) / count), axis=-1)
    herd_centroid = cattle_pos.mean(1)
    diff = drone_centroid - herd_centroid
    return Geometry(
        neighbour_dx=ndx,
        neighbour_dy=ndy,
        neighbour_distance=nd,
        neighbour_valid=valid,
        neighbour_index=index,
        cow_dx=cdx,
        cow_dy=cdy,
        cow_distance=cd,
        drone_centroid=drone_centroid,
        herd_centroid=herd_centroid,
        centroid_distance=np.sqrt(diff[:, 0] * diff[:, 0] + diff[:, 1] * diff[:, 1]),
    )


def _write_disc(view: np.ndarray, dx: np.ndarray, dy: np.ndarray, distance: np.ndarray, scale: float) -> None:
    """Write ``(dx, dy) / scale``, scaled down onto the unit disc when longer (direction kept), into
    ``view`` ``(..., 2)``; 0 where ``distance`` is inf. ``dx``, ``dy``, ``distance`` are ``(...)``.

    (Contiguous temporaries and one strided assignment each: several times faster than ufuncs writing
    into the strided float32 view.) A ``(W, D, k, 2)`` block (the cows' and the neighbours' vectors) goes
    through one compiled loop instead (:func:`herdctl.world.step_kernel.write_disc`, the same bits).
    """
    if view.ndim == 4 and dx.ndim == dy.ndim == distance.ndim == 3:
        _kernel().write_disc(view, dx, dy, distance, float(scale))
        return
    factor = 1.0 / np.maximum(distance, scale)
    view[..., 0] = dx * factor
    view[..., 1] = dy * factor


# The compiled writer's goal vectors where the layout has no goal slice (never read).
_NO_GOAL = np.zeros((1, 1, 2))


class ObservationBuilder:
    """Writes paper eq. (8) observations through an observation :class:`Layout`.

    Normalisation, slice by slice (see :func:`herdctl.env.layout.observation_layout`):

    - ``own_state``: altitude as ``(z - target) / target``; roll, pitch, yaw over ``obs.angle_scale``;
      velocity over the drone top speed; rates over ``obs.rate_scale``; all clipped to [-1, 1].
    - ``neighbour_xy`` / ``cattle_xy``: the relative vector over ``obs.drone_range`` / ``obs.cattle_range``,
      scaled down onto the unit disc when longer, so that far objects still give their direction.
    - ``neighbour_flag``: 1 where the neighbour slot holds a drone.
    - ``neighbour_velocity`` (herdctl, off in the paper's eq. 8): each neighbour's velocity relative to this
      drone over twice the drone top speed, so in [-1, 1]; 0 when absent. Positions alone do not say
      whether a neighbour closes in, and a memoryless policy cannot difference them.
    - ``goal_xy`` (herdctl, ``obs.goal``, task=drive): the goal paddock's centre relative to this drone over
      ``obs.cattle_range``, onto the unit disc as the cows. Without it a drone sees only relative vectors to
      drones and cows, so nothing says where the paddock lies.
    - ``action_buffer``: the drone's own past actions, as taken (already in [-1, 1]).
    - ``active``: 1 (a flying drone's observation; padded slots are all zero, this flag included).

    Padded drone slots get an all-zero observation.
    """

    def __init__(self, layout: Layout, obs: ObservationConfig, world: WorldConfig) -> None:
        self.layout = layout
        self.config = obs
        self.k = obs.neighbour_drones
        self.m = obs.cattle_slots(world)
        drone = world.env.drone
        self.own_offset = np.zeros(10)
        self.own_offset[0] = drone.altitude
        self.own_scale = np.array(
            [1.0 / drone.altitude]
            + [1.0 / obs.angle_scale] * 3
            + [1.0 / drone.max_speed] * 3
            + [1.0 / obs.rate_scale] * 3
        )
        self._own = layout["own_state"].index
        self._neighbours = layout["neighbour_xy"].index if "neighbour_xy" in layout else None
        self._flags = layout["neighbour_flag"].index if "neighbour_flag" in layout else None
        self._neighbour_velocity = (
            layout["neighbour_velocity"].index if "neighbour_velocity" in layout else None
        )
        self._relative_speed_scale = 1.0 / (2.0 * drone.max_speed)
        self._cattle = layout["cattle_xy"].index
        self._buffer = layout["action_buffer"].index if "action_buffer" in layout else None
        self._goal = layout["goal_xy"].index if "goal_xy" in layout else None
        self._active = layout["active"].offset if "active" in layout else None

        def offset(name: str) -> int:
            return layout[name].offset if name in layout else -1

        # The slices' offsets for the compiled writer (-1: absent), then k and m, then the goal's.
        names = ("own_state", "neighbour_xy", "neighbour_flag", "neighbour_velocity", "cattle_xy")
        self._offsets = np.array(
            [
                *(offset(name) for name in (*names, "action_buffer", "active")),
                self.k,
                self.m,
                offset("goal_xy"),
            ],
            dtype=np.int64,
        )
        if self._neighbours is None:  # flags and velocities are written with the neighbours' vectors only
            self._offsets[2] = self._offsets[3] = -1

    def write(
        self,
        out: np.ndarray,
        own_state: np.ndarray,
        geo: Geometry,
        action_buffer: np.ndarray,
        mask: np.ndarray,
        padded: tuple[np.ndarray, np.ndarray] | None = None,
        goal_dxy: np.ndarray | None = None,
    ) -> None:
        """Fill ``out`` ``(W, D, obs_size)`` float32 with the observations of every slot: one compiled pass
        (:func:`herdctl.world.step_kernel.write_observation`), the bits of :meth:`write_numpy`, which
        documents the arguments (``padded`` is implied by ``mask`` here), the goal slice (``obs.goal``)
        included; for an ``out`` that is not C-contiguous float32 the NumPy code writes the whole
        observation."""
        if out.dtype != np.float32 or not out.flags.c_contiguous:
            self.write_numpy(out, own_state, geo, action_buffer, mask, padded, goal_dxy)
            return
        if self._goal is None:
            goal_dxy = _NO_GOAL
        elif goal_dxy is None:
            raise ValueError("the observation's goal_xy slice (obs.goal) needs goal_dxy")
        _kernel().write_observation(
            out,
            np.ascontiguousarray(own_state, dtype=float),
            self.own_offset,
            self.own_scale,
            np.ascontiguousarray(mask, dtype=bool),
            self._offsets,
            geo.neighbour_dx,
            geo.neighbour_dy,
            geo.neighbour_distance,
            geo.neighbour_valid,
            geo.neighbour_index,
            float(self.config.drone_range),
            self._relative_speed_scale,
            geo.cow_dx,
            geo.cow_dy,
            geo.cow_distance,
            float(self.config.cattle_range),
            np.ascontiguousarray(action_buffer, dtype=float),
            np.ascontiguousarray(goal_dxy, dtype=float),
        )

    def _write_goal(self, out: np.ndarray, goal_dxy: np.ndarray | None) -> None:
        """The ``goal_xy`` slice of every slot (padded ones too: the caller zeroes those)."""
        if goal_dxy is None:
            raise ValueError("the observation's goal_xy slice (obs.goal) needs goal_dxy")
        gx, gy = goal_dxy[..., 0], goal_dxy[..., 1]
        _write_disc(out[..., self._goal], gx, gy, np.sqrt(gx * gx + gy * gy), self.config.cattle_range)

    def write_numpy(
        self,
        out: np.ndarray,
        own_state: np.ndarray,
        geo: Geometry,
        action_buffer: np.ndarray,
        mask: np.ndarray,
        padded: tuple[np.ndarray, np.ndarray] | None = None,
        goal_dxy: np.ndarray | None = None,
    ) -> None:
        """:meth:`write` slice by slice in NumPy (the reference of its compiled pass): fill ``out``
        ``(W, D, obs_size)`` float32 with the observations of every slot.

        :param own_state: ``(W, D, 10)`` the backend's own state (m, rad, m/s, rad/s).
        :param geo: this step's :class:`Geometry` (with at least ``neighbour_drones`` neighbours and
            ``nearby_cattle`` cows).
        :param action_buffer: ``(W, D, B, 2)`` past actions, newest first.
        :param mask: ``(W, D)`` bool, the drones that fly.
        :param padded: ``np.nonzero(~mask)`` if already at hand.
        :param goal_dxy: ``(W, D, 2)`` the goal paddock's centre minus each drone's position, m; needed only
            when the layout has ``goal_xy`` (``obs.goal``).
        """
        worlds, slots = mask.shape
        own = (own_state - self.own_offset) * self.own_scale
        np.clip(own, -1.0, 1.0, out=own)
        out[..., self._own] = own
        k, m = self.k, self.m
        if self._neighbours is not None:
            view = out[..., self._neighbours].reshape(worlds, slots, k, 2)
            _write_disc(
                view,
                geo.neighbour_dx[..., :k],
                geo.neighbour_dy[..., :k],
                geo.neighbour_distance[..., :k],
                self.config.drone_range,
            )
            if self._flags is not None:
                out[..., self._flags] = geo.neighbour_valid[..., :k]
            if self._neighbour_velocity is not None:
                vel = own_state[..., 4:6]  # (W, D, 2) m/s, OWN_STATE_FIELDS' vel_x, vel_y
                rows = np.arange(worlds)[:, None, None]
                rel = vel[rows, geo.neighbour_index[..., :k]] - vel[:, :, None, :]
                rel *= (geo.neighbour_valid[..., :k] * self._relative_speed_scale)[..., None]
                out[..., self._neighbour_velocity] = rel.reshape(worlds, slots, 2 * k)
        view = out[..., self._cattle].reshape(worlds, slots, m, 2)
        _write_disc(
            view,
            geo.cow_dx[..., :m],
            geo.cow_dy[..., :m],
            geo.cow_distance[..., :m],
            self.config.cattle_range,
        )
        if self._goal is not None:
            self._write_goal(out, goal_dxy)
        if self._buffer is not None:
            out[..., self._buffer] = action_buffer.reshape(worlds, slots, -1)
        if self._active is not None:
            out[..., self._active] = 1.0
        out[np.nonzero(~mask) if padded is None else padded] = 0.0


def write_global_state(
    out: np.ndarray,
    layout: Layout,
    world: WorldConfig,
    obs: ObservationConfig,
    *,
    drone_pos: np.ndarray,
    drone_vel: np.ndarray,
    drone_mask: np.ndarray,
    cattle_pos: np.ndarray,
    cattle_vel: np.ndarray,
    time_left: np.ndarray,
    success_hold: np.ndarray | None = None,
    goal_centre: np.ndarray | None = None,
) -> None:
    """Fill ``out`` ``(W, state_size)`` with the global state of every world (for a centralised critic).

    :param drone_pos, drone_vel: ``(W, D, 2)`` m, m/s (zeros in padded slots).
    :param drone_mask: ``(W, D)`` bool.
    :param cattle_pos, cattle_vel: ``(W, n, 2)`` m, m/s.
    :param time_left: ``(W,)`` fraction of the episode's time left, in [0, 1].
    :param success_hold: ``(W,)`` the spacing success test's hold progress in [0, 1]
        (:func:`herdctl.env.terminations.hold_progress`); needed only when ``layout`` has its slice
        (``obs.critic_clocks``).
    :param goal_centre: ``(W, 2)`` each world's goal paddock centre, m; needed only when ``layout`` has
        its ``goal_xy`` slice (``obs.goal``).
    """
    worlds, slots = drone_mask.shape
    n = cattle_pos.shape[1]
    scale = obs.state_range
    herd = cattle_pos.mean(1)  # (W, 2)
    rx = (drone_pos[..., 0] - herd[:, :1]) * drone_mask
    ry = (drone_pos[..., 1] - herd[:, 1:]) * drone_mask
    view = out[:, layout["drone_xy"].index].reshape(worlds, slots, 2)
    _write_disc(view, rx, ry, np.sqrt(rx * rx + ry * ry), scale)
    vel = np.clip(drone_vel.reshape(worlds, -1) * (1.0 / world.env.drone.max_speed), -1.0, 1.0)
    out[:, layout["drone_velocity"].index] = vel
    out[:, layout["drone_active"].index] = drone_mask
    cx = cattle_pos[..., 0] - herd[:, :1]
    cy = cattle_pos[..., 1] - herd[:, 1:]
    view = out[:, layout["cattle_xy"].index].reshape(worlds, n, 2)
    _write_disc(view, cx, cy, np.sqrt(cx * cx + cy * cy), scale)
    cvel = np.clip(cattle_vel.reshape(worlds, -1) * (1.0 / world.env.cattle.max_speed), -1.0, 1.0)
    out[:, layout["cattle_velocity"].index] = cvel
    count = np.maximum(drone_mask.sum(1), 1)
    gx = rx.sum(1) / count
    gy = ry.sum(1) / count
    _write_disc(out[:, layout["drone_centroid"].index], gx, gy, np.sqrt(gx * gx + gy * gy), scale)
    if "goal_xy" in layout:
        if goal_centre is None:
            raise ValueError("the global state's goal_xy slice (obs.goal) needs goal_centre")
        qx = goal_centre[:, 0] - herd[:, 0]
        qy = goal_centre[:, 1] - herd[:, 1]
        _write_disc(out[:, layout["goal_xy"].index], qx, qy, np.sqrt(qx * qx + qy * qy), scale)
    out[:, layout["time_left"].index][:, 0] = time_left
    if "success_hold" in layout:
        if success_hold is None:
            raise ValueError("the global state's success_hold slice (obs.critic_clocks) needs success_hold")
        out[:, layout["success_hold"].index][:, 0] = success_hold
