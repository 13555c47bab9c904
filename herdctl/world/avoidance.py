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
    slots = mask.shape[1]
    rel = position[:, None, :, :] - position[:, :, None, :]  # (W, D, D, 2): [w, i, j] = p_j - p_i
    dist = np.sqrt((rel * rel).sum(-1))
    near = (
        mask[:, :, None] & mask[:, None, :] & ~np.eye(slots, dtype=bool)[None] & (dist < config.sensing_range)
    )
    if not near.any():
        return command * mask[..., None]
    n = rel / np.maximum(dist, 1e-9)[..., None]
    # Allowed closing speed of u_i along n, plus the neighbour's own speed along n.
    bound = config.gain * (dist - config.safe_distance) + (velocity[:, None, :, :] * n).sum(-1)
    u = command.copy()
    for _ in range(config.passes):
        excess = np.maximum((u[:, :, None, :] * n).sum(-1) - bound, 0.0) * near  # (W, D, D)
        count = (excess > 0).sum(-1)
        if not count.any():
            break
        u -= (excess[..., None] * n).sum(2) / np.maximum(count, 1)[..., None]
    speed = np.sqrt((u * u).sum(-1, keepdims=True))
    u *= np.minimum(1.0, max_speed / np.maximum(speed, 1e-12))
    return u * mask[..., None]
