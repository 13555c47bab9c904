"""Onboard collision avoidance: a velocity-level barrier on the drones' commands, batched over worlds.

For drones ``i`` and ``j`` at distance ``d`` with ``n`` the unit vector from ``i`` to ``j``, drone ``i``'s
command ``u_i`` must satisfy ``(u_i - v_j) . n <= gain (d - safe_distance)``: it may close in on ``j`` (as
``j`` moves now) only as fast as its margin allows, and must open the gap below ``safe_distance``. Each
drone uses only what it senses (positions and velocities of the drones within ``sensing_range``), so the
filter is as decentralised as the policy. The constraints are met by a few simultaneous corrections (each
violated constraint's excess removed along ``n``, shared between the violated ones) rather than an exact QP:
cheap enough for every training step, and close to the projection once the drones are apart.

Config: :class:`herdctl.config.AvoidanceConfig` (``env.avoidance``), off in the paper's world.
"""

from __future__ import annotations

import numpy as np

from herdctl.config import AvoidanceConfig


def avoid_collisions(
    command: np.ndarray,
    position: np.ndarray,
    velocity: np.ndarray,
    mask: np.ndarray,
    config: AvoidanceConfig,
    max_speed: float,
) -> np.ndarray:
    """Velocity commands ``(W, D, 2)`` with the barrier applied (a new array).

    Args:
        command: ``(W, D, 2)`` the controller's planar velocity commands, m/s.
        position: ``(W, D, 2)`` drone positions, m.
        velocity: ``(W, D, 2)`` drone velocities, m/s.
        mask: ``(W, D)`` bool, the drones that fly (others neither move nor count as obstacles).
        config: the barrier's parameters.
        max_speed: the drones' top speed, m/s (the result is clipped to it).
    """
    worlds, slots = mask.shape
    x, y = position[..., 0], position[..., 1]
    dx = x[:, None, :] - x[:, :, None]  # (W, D, D): [w, i, j] = p_j - p_i
    dy = y[:, None, :] - y[:, :, None]
    d2 = dx * dx + dy * dy
    near = mask[:, :, None] & mask[:, None, :] & (d2 < config.sensing_range**2)
    near &= ~np.eye(slots, dtype=bool)[None]
    w, i, j = np.nonzero(near)  # the sensed pairs only: a few per drone once the drones are apart
    u = (command * mask[..., None]).reshape(-1, 2)
    if w.size == 0:
        return u.reshape(command.shape)
    dist = np.sqrt(d2[w, i, j])
    inv = 1.0 / np.maximum(dist, 1e-9)
    nx, ny = dx[w, i, j] * inv, dy[w, i, j] * inv
    # Allowed speed of u_i along n: the margin's allowance plus the neighbour's own speed along n.
    bound = config.gain * (dist - config.safe_distance) + velocity[w, j, 0] * nx + velocity[w, j, 1] * ny
    row = w * slots + i
    rows = worlds * slots
    for _ in range(config.passes):
        excess = u[row, 0] * nx + u[row, 1] * ny - bound
        violated = excess > 0
        if not violated.any():
            break
        r, e = row[violated], excess[violated]
        share = 1.0 / np.maximum(np.bincount(r, minlength=rows), 1)
        u[:, 0] -= np.bincount(r, weights=e * nx[violated], minlength=rows) * share
        u[:, 1] -= np.bincount(r, weights=e * ny[violated], minlength=rows) * share
    speed = np.sqrt((u * u).sum(-1, keepdims=True))
    u *= np.minimum(1.0, max_speed / np.maximum(speed, 1e-12))
    return u.reshape(command.shape)
