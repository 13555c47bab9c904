"""A test controller that tries to break shields: every drone at top speed into the herd or a drone.

``target: herd``: each drone flies straight at the herd's centroid, so the drones converge on one point
inside the herd and meet its cows on the way. ``target: drone``: each drone flies straight at its nearest
other flying drone, head-on. Neither leaves any room to brake: with ``shield=off`` drones collide and cut
through the herd; with a shield every such approach is the shield's to stop. Config
:class:`herdctl.control.config.RushConfig` (``conf/controller/rush.yaml``).
"""

from __future__ import annotations

import numpy as np

from herdctl.control.base import Controller
from herdctl.control.config import RushConfig
from herdctl.world import HerdingWorld

_TINY = 1e-9  # m, below this a drone is on its target and keeps still


class RushController(Controller):
    """Top speed towards the herd's centroid or the nearest other drone.

    :param config: which target (``target: herd`` or ``drone``).
    """

    def __init__(self, config: RushConfig | None = None) -> None:
        self.config = config if config is not None else RushConfig()
        self.config.validate()

    def reset(self, world: HerdingWorld, worlds: np.ndarray | None = None) -> None:
        """Rushing keeps no memory."""

    def act(self, world: HerdingWorld) -> np.ndarray:
        """``(W, D, 2)`` m/s: top speed at the target; 0 in padded slots."""
        pos, mask = world.drone_pos, world.drone_mask
        if self.config.target == "herd":
            goal = np.broadcast_to(world.cattle_pos.mean(1)[:, None, :], pos.shape)
        else:
            rel = pos[:, None, :, :] - pos[:, :, None, :]  # [w, i, j] = x_j - x_i
            dist = np.sqrt((rel * rel).sum(-1))
            pair = mask[:, :, None] & mask[:, None, :] & ~np.eye(mask.shape[1], dtype=bool)
            nearest = np.where(pair, dist, np.inf).argmin(-1)  # (W, D)
            goal = np.take_along_axis(pos, nearest[..., None], axis=1)
        heading = goal - pos
        norm = np.sqrt((heading * heading).sum(-1, keepdims=True))
        speed = world.config.env.drone.max_speed
        command = np.where(norm > _TINY, speed * heading / np.maximum(norm, _TINY), 0.0)
        return command * mask[..., None]
