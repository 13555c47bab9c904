"""The step's geometry, the actor's observation (paper eq. 8) and the critic's global state, batched.

Everything is computed for ``W`` worlds and ``D`` drone slots at once from the world's arrays; there is no
loop over drones. :func:`geometry` finds each drone's nearest drones and cows once per step, and both the
observation and the rewards read it. Layouts (offsets, lengths, normalisation) are in
:mod:`herdctl.env.layout`; this module writes through them.
"""

from __future__ import annotations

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


def nearest_first(d2: np.ndarray, k: int) -> np.ndarray:
    """Column indices ``(..., k)`` of the ``k`` smallest entries of each row of ``d2``, smallest first.

    ``d2`` holds non-negative floats (squared distances, inf allowed), whose IEEE bit patterns sort as
    integers in the same order as the values. The row's column index is packed into the low mantissa bits
    (``ceil(log2(cols))`` of them, a relative change below 1e-14) and one integer sort orders both at
    once, ties by column: about twice as fast as ``argsort`` on these short rows, and the same order on
    every machine.
    """
    cols = d2.shape[-1]
    bits = max(1, (cols - 1).bit_length())
    low = np.int64((1 << bits) - 1)
    key = (np.ascontiguousarray(d2, dtype=np.float64).view(np.int64) & ~low) | np.arange(cols, dtype=np.int64)
    key.sort(axis=-1)
    return key[..., :k] & low


def _flat_rows(worlds: int, rows: int, cols: int) -> np.ndarray:
    """``(W, rows, 1)`` offsets of each row in a flattened ``(W, rows, cols)`` array."""
    return (np.arange(worlds * rows) * cols).reshape(worlds, rows, 1)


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
    dx = (x[:, None, :] - x[:, :, None]).reshape(-1)  # (W, D, D) flat: [w, i, j] = x_j - x_i
    dy = (y[:, None, :] - y[:, :, None]).reshape(-1)
    d2 = dx * dx + dy * dy
    other = (drone_mask[:, None, :] & ~np.eye(slots, dtype=bool)[None]).reshape(-1)
    d2[~other] = np.inf
    cols = slots
    if k_drones >= slots:  # more neighbour slots than other drones: pad with absent columns
        extra = k_drones - slots + 1
        pad = ((0, 0), (0, 0), (0, extra))
        d2 = np.pad(d2.reshape(worlds, slots, slots), pad, constant_values=np.inf).reshape(-1)
        dx = np.pad(dx.reshape(worlds, slots, slots), pad).reshape(-1)
        dy = np.pad(dy.reshape(worlds, slots, slots), pad).reshape(-1)
        cols = slots + extra
    d2 = d2.reshape(worlds, slots, cols)
    columns = nearest_first(d2, k_drones)
    flat = columns + _flat_rows(worlds, slots, cols)
    nd2 = d2.reshape(-1)[flat]
    valid = nd2 < np.inf
    ndx = np.where(valid, dx[flat], 0.0)
    ndy = np.where(valid, dy[flat], 0.0)

    cdx = (cattle_pos[:, None, :, 0] - x[:, :, None]).reshape(-1)  # (W, D, n) flat: cow - drone
    cdy = (cattle_pos[:, None, :, 1] - y[:, :, None]).reshape(-1)
    cd2 = (cdx * cdx + cdy * cdy).reshape(worlds, slots, n)
    cflat = nearest_first(cd2, k_cows) + _flat_rows(worlds, slots, n)

    count = np.maximum(drone_mask.sum(1), 1)
    drone_centroid = np.stack(((x * drone_mask).sum(1) / count, (y * drone_mask).sum(1) / count), axis=-1)
    herd_centroid = cattle_pos.mean(1)
    diff = drone_centroid - herd_centroid
    return Geometry(
        neighbour_dx=ndx,
        neighbour_dy=ndy,
        neighbour_distance=np.sqrt(nd2),
        neighbour_valid=valid,
        neighbour_index=np.where(valid, columns, 0),
        cow_dx=cdx[cflat],
        cow_dy=cdy[cflat],
        cow_distance=np.sqrt(cd2.reshape(-1)[cflat]),
        drone_centroid=drone_centroid,
        herd_centroid=herd_centroid,
        centroid_distance=np.sqrt(diff[:, 0] * diff[:, 0] + diff[:, 1] * diff[:, 1]),
    )


def _write_disc(view: np.ndarray, dx: np.ndarray, dy: np.ndarray, distance: np.ndarray, scale: float) -> None:
    """Write ``(dx, dy) / scale``, scaled down onto the unit disc when longer (direction kept), into
    ``view`` ``(..., 2)``; 0 where ``distance`` is inf. ``dx``, ``dy``, ``distance`` are ``(...)``.

    (Contiguous temporaries and one strided assignment each: several times faster than ufuncs writing
    into the strided float32 view.)
    """
    factor = 1.0 / np.maximum(distance, scale)
    view[..., 0] = dx * factor
    view[..., 1] = dy * factor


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
        self._active = layout["active"].offset if "active" in layout else None

    def write(
        self,
        out: np.ndarray,
        own_state: np.ndarray,
        geo: Geometry,
        action_buffer: np.ndarray,
        mask: np.ndarray,
        padded: tuple[np.ndarray, np.ndarray] | None = None,
    ) -> None:
        """Fill ``out`` ``(W, D, obs_size)`` float32 with the observations of every slot.

        :param own_state: ``(W, D, 10)`` the backend's own state (m, rad, m/s, rad/s).
        :param geo: this step's :class:`Geometry` (with at least ``neighbour_drones`` neighbours and
            ``nearby_cattle`` cows).
        :param action_buffer: ``(W, D, B, 2)`` past actions, newest first.
        :param mask: ``(W, D)`` bool, the drones that fly.
        :param padded: ``np.nonzero(~mask)`` if already at hand.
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
) -> None:
    """Fill ``out`` ``(W, state_size)`` with the global state of every world (for a centralised critic).

    :param drone_pos, drone_vel: ``(W, D, 2)`` m, m/s (zeros in padded slots).
    :param drone_mask: ``(W, D)`` bool.
    :param cattle_pos, cattle_vel: ``(W, n, 2)`` m, m/s.
    :param time_left: ``(W,)`` fraction of the episode's time left, in [0, 1].
    :param success_hold: ``(W,)`` the spacing success test's hold progress in [0, 1]
        (:func:`herdctl.env.terminations.hold_progress`); needed only when ``layout`` has its slice
        (``obs.critic_clocks``).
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
    out[:, layout["time_left"].index][:, 0] = time_left
    if "success_hold" in layout:
        if success_hold is None:
            raise ValueError("the global state's success_hold slice (obs.critic_clocks) needs success_hold")
        out[:, layout["success_hold"].index][:, 0] = success_hold
