"""Strombom et al. (2014) collect-and-drive shepherding, generalised to several drones by splitting the herd's
perimeter into angular sectors.

Source: D. Strombom, R. P. Mann, A. M. Wilson, S. Hailes, A. J. Morton, D. J. T. Sumpter, A. J. King,
"Solving the shepherding problem: heuristics for herding autonomous, interacting agents", J. R. Soc.
Interface 11: 20140719 (2014). Reimplemented from the rules as published; no code is taken from anywhere.

**The published single-shepherd rule.** With ``N`` agents, ``r_a`` their interaction (repulsion) distance
and ``c`` their global centre of mass (GCM):

- if the agent furthest from ``c`` lies beyond ``f(N) = r_a N^(2/3)``, the shepherd **collects** it: it
  moves to the collecting point ``r_a`` behind that agent on the line from ``c`` through it, so that the
  agent is pushed back towards the herd;
- otherwise it **drives**: it moves to the driving point ``r_a sqrt(N)`` behind ``c`` on the line from the
  target through ``c``, so that the whole herd is pushed towards the target;
- close to an agent the shepherd stops (the paper: within ``3 r_a``), so as not to split the herd.

**What it optimises.** Transport: a cohesive herd brought to a target. It has no notion of enclosure, and
one shepherd (or several playing the same rule, which then all chase the same point) can only push from one
side, so on herdctl's encirclement task (paper section 4.2's winding-number effectiveness) the published
rule scores zero: every drone stands on one side of the herd.

**The multi-drone extension (herdctl).** Each drone takes the rule for its own angular sector of the herd,
as in the sector ("static arena partitioning") target selection of multi-herder shepherding (Auletta,
Fiore, Richardson, di Bernardo, "Herding stochastic autonomous agents via local control rules and online
global target selection strategies", Autonomous Robots 46, 2022; arXiv 2010.00386). Around the GCM, drone
``i`` at bearing ``theta_i`` owns the bearings up to halfway to its two angular neighbours,
``[theta_i - g_cw/2, theta_i + g_ccw/2)`` (``g`` the angular gaps to them). Then, per drone:

1. **Collect** when the furthest cow *of its sector* lies beyond ``f(N)``: go to ``collect_offset`` behind
   that cow, seen from the GCM.
2. Otherwise **hold** (``mode: encircle``): stand at the sector's middle bearing
   ``theta_i + (g_ccw - g_cw)/4`` at the hold radius ``max(drive_distance, rho_sector + hold_margin)``
   (``rho_sector`` the sector's furthest cow). Moving to the middle of one's sector is consensus on the
   gaps: the drones spread evenly round the herd and ring it, each just outside its own part of the edge.
   With ``mode: drive`` (or ``auto`` with ``task=drive``) the drones that do not collect **drive** towards
   the task's goal paddock (``env.goal``): they spread evenly, in their angular order, over an arc of
   ``drive_arc`` centred on the bearing behind the herd (from the goal through the GCM), each
   ``collect_offset`` behind the herd's edge on its bearing (the furthest projection of a cow on it): the
   herders' arc behind the herd of Pierson and Schwager ("Controlling noncooperative herds with robotic
   herders", IEEE Trans. Robotics 34(2), 2018). With ``drive_arc: 0`` the drone whose sector contains
   the bearing behind the herd drives alone, from ``collect_offset`` behind its sector's furthest cow on
   that bearing, while the others hold their sectors as flankers. Strombom's driving point
   ``r_a sqrt(N)`` behind the GCM lies well inside his agents' reaction range (``r_s`` is tens of
   ``r_a``); herdctl's cows react to a drone within 1.1 m only, so the drivers stand just behind the
   herd's back instead, and ``r_a sqrt(N)`` is the holding drones' least radius.

Why sectors: they keep Strombom's rule intact per drone, divide the work without negotiation, and turn a
one-sided pusher into a ring, which is what the encirclement task scores. What each drone senses: the cows
(for the GCM, its sector's cows and their distances; the observation holds every cow, paper eq. 8), its own
position, and the bearings of its two angular neighbours around the GCM (on a ring these are among its
nearest drones). It needs nothing global beyond the herd, and no leader or message passing.

**Motion.** Drones steer in polar coordinates about the GCM, ``v = k ((R - rho) e_r + rho wrap(phi - theta)
e_theta)`` clipped to ``max_speed``, so a drone on its way to the far side of the herd spirals round it
rather than cutting through it. Strombom's stop rule becomes: within ``stop_distance`` of a cow a drone
does not close on its nearest cow (it may still slide along or back away), so it is never frozen next to a
cow. Shapes: ``W`` worlds, ``D`` drone slots (``(W, D)`` mask), ``n`` cows; commands ``(W, D, 2)`` m/s.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from herdctl.control.base import Controller
from herdctl.control.config import StrombomConfig
from herdctl.world import HerdingWorld

_TINY = 1e-9  # m (or rad): below this a vector has no direction
_TWO_PI = 2.0 * np.pi


def _wrap(angle: np.ndarray) -> np.ndarray:
    """Angles wrapped into ``[-pi, pi)``."""
    return (angle + np.pi) % _TWO_PI - np.pi


@dataclass
class StrombomPlan:
    """One step's decisions (``W`` worlds, ``D`` slots; inactive slots hold zeros and False).

    :param centre: ``(W, 2)`` the herd's GCM, m.
    :param bearing: ``(W, D)`` each drone's bearing from the GCM, rad.
    :param gap_ccw, gap_cw: ``(W, D)`` angular gaps to the next drone counter-clockwise / clockwise, rad
        (``2 pi`` for a lone drone).
    :param furthest: ``(W, D)`` index of the furthest cow of each drone's sector (-1 for an empty sector).
    :param sector_radius: ``(W, D)`` that cow's distance from the GCM, m (0 for an empty sector).
    :param collecting: ``(W, D)`` bool, the drone collects (its sector's furthest cow is beyond ``f(N)``).
    :param driving: ``(W, D)`` bool, the drone drives the herd (``mode: drive`` only).
    :param goal_radius, goal_bearing: ``(W, D)`` the drone's goal in polar coordinates about the GCM, m, rad.
    :param goal: ``(W, D, 2)`` the same goal in the world frame, m.
    """

    centre: np.ndarray
    bearing: np.ndarray
    gap_ccw: np.ndarray
    gap_cw: np.ndarray
    furthest: np.ndarray
    sector_radius: np.ndarray
    collecting: np.ndarray
    driving: np.ndarray
    goal_radius: np.ndarray
    goal_bearing: np.ndarray
    goal: np.ndarray


def angular_gaps(bearing: np.ndarray, mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Gaps ``(gap_ccw, gap_cw)``, each ``(W, D)`` rad, from each active drone to its angular neighbours.

    ``bearing (W, D)`` rad, ``mask (W, D)`` bool. A lone drone has ``2 pi`` on both sides; inactive slots 0.
    """
    W, D = bearing.shape
    key = np.where(mask, bearing, np.inf)  # inactive slots sort last
    order = np.argsort(key, axis=1, kind="stable")
    ordered = np.take_along_axis(key, order, axis=1)
    count = np.maximum(mask.sum(1), 1)[:, None]
    rank = np.arange(D)[None, :]
    nxt = np.take_along_axis(ordered, (rank + 1) % count, axis=1)
    prv = np.take_along_axis(ordered, (rank - 1) % count, axis=1)
    valid = rank < count
    ordered = np.where(valid, ordered, 0.0)
    ccw = np.where(valid, (np.where(valid, nxt, 0.0) - ordered) % _TWO_PI, 0.0)
    cw = np.where(valid, (ordered - np.where(valid, prv, 0.0)) % _TWO_PI, 0.0)
    lone = (count == 1) & valid
    ccw, cw = np.where(lone, _TWO_PI, ccw), np.where(lone, _TWO_PI, cw)
    gap_ccw, gap_cw = np.zeros((W, D)), np.zeros((W, D))
    np.put_along_axis(gap_ccw, order, ccw, axis=1)
    np.put_along_axis(gap_cw, order, cw, axis=1)
    return gap_ccw * mask, gap_cw * mask


class StrombomController(Controller):
    """Strombom's collect-and-drive rule per angular sector of the herd (module docstring).

    :param config: the herder's parameters (``conf/controller/strombom.yaml``), validated here.

    :ivar last_plan: the :class:`StrombomPlan` of the last :meth:`act` (None before).
    """

    def __init__(self, config: StrombomConfig | None = None) -> None:
        self.config = config if config is not None else StrombomConfig()
        self.config.validate()
        self.last_plan: StrombomPlan | None = None

    def reset(self, world: HerdingWorld, worlds: np.ndarray | None = None) -> None:
        """The rule is memoryless: nothing to clear."""

    def parameters(self, n_cows: int, lattice_distance: float) -> tuple[float, float, float]:
        """``(r_a, f(N), drive_distance)`` in m for a herd of ``n_cows``, the defaults Strombom's:
        ``r_a`` the cows' spacing, ``f(N) = r_a N^(2/3)``, driving distance ``r_a sqrt(N)``."""
        cfg = self.config
        r_a = lattice_distance if cfg.agent_distance is None else cfg.agent_distance
        threshold = r_a * n_cows ** (2.0 / 3.0) if cfg.collect_threshold is None else cfg.collect_threshold
        drive = r_a * np.sqrt(n_cows) if cfg.drive_distance is None else cfg.drive_distance
        return r_a, threshold, float(drive)

    def drives(self, has_goal: bool) -> bool:
        """Whether the rule drives (``mode: drive``, or ``auto`` with a goal paddock) or encircles."""
        return self.config.mode == "drive" or (self.config.mode == "auto" and has_goal)

    def plan(
        self,
        drone_pos: np.ndarray,
        mask: np.ndarray,
        cows: np.ndarray,
        lattice_distance: float,
        target: np.ndarray | None = None,
    ) -> StrombomPlan:
        """Every drone's role and goal.

        :param drone_pos: ``(W, D, 2)`` m; mask: ``(W, D)`` bool; cows: ``(W, n, 2)`` m.
        :param lattice_distance: the cows' spacing ``d``, m (the default ``r_a``).
        :param target: ``(W, 2)`` where the herd is driven, m (the goal paddock's centre, task=drive); with
            it the rule drives unless ``mode: encircle``; without it, ``mode: drive`` is refused.
        """
        cfg = self.config
        drive_mode = self.drives(target is not None)
        if drive_mode and target is None:
            raise ValueError("controller.mode=drive needs a goal paddock to drive to (task=drive)")
        _, threshold, drive = self.parameters(cows.shape[1], lattice_distance)
        centre = cows.mean(1)  # (W, 2) GCM
        rel = drone_pos - centre[:, None, :]
        bearing = np.arctan2(rel[..., 1], rel[..., 0]) * mask
        gap_ccw, gap_cw = angular_gaps(bearing, mask)

        cow_rel = cows - centre[:, None, :]
        cow_radius = np.sqrt((cow_rel * cow_rel).sum(-1))  # (W, n)
        cow_bearing = np.arctan2(cow_rel[..., 1], cow_rel[..., 0])
        offset = _wrap(cow_bearing[:, None, :] - bearing[..., None])  # (W, D, n)
        own = (offset >= -0.5 * gap_cw[..., None]) & (offset < 0.5 * gap_ccw[..., None]) & mask[..., None]
        owned_radius = np.where(own, cow_radius[:, None, :], -1.0)
        furthest = owned_radius.argmax(-1)
        sector_radius = np.maximum(np.take_along_axis(owned_radius, furthest[..., None], -1)[..., 0], 0.0)
        furthest = np.where(own.any(-1), furthest, -1)
        collecting = (sector_radius > threshold) & mask

        # Hold: the sector's middle bearing, just outside its part of the herd's edge.
        goal_bearing = _wrap(bearing + 0.25 * (gap_ccw - gap_cw))
        goal_radius = np.maximum(drive, sector_radius + cfg.hold_margin)
        driving = np.zeros_like(mask)
        if drive_mode:
            back = centre - np.asarray(target, dtype=float).reshape(-1, 2)  # (W, 2): target -> GCM
            has_back = np.sqrt((back * back).sum(-1)) > _TINY
            behind = np.arctan2(back[:, 1], back[:, 0])
            if cfg.drive_arc > 0:
                slot = self._arc_slots(bearing, mask, behind, cfg.drive_arc)
                driving = mask & ~collecting & has_back[:, None]
                # Just behind the herd's edge along the slot's bearing: its furthest cow projected on it.
                u = np.stack([np.cos(slot), np.sin(slot)], axis=-1)  # (W, D, 2)
                edge = np.maximum((cow_rel[:, None, :, :] * u[:, :, None, :]).sum(-1).max(-1), 0.0)
                goal_bearing = np.where(driving, slot, goal_bearing)
                goal_radius = np.where(driving, edge + cfg.collect_offset, goal_radius)
            else:
                off = _wrap(behind[:, None] - bearing)
                driving = (
                    (off >= -0.5 * gap_cw) & (off < 0.5 * gap_ccw) & mask & ~collecting & has_back[:, None]
                )
                goal_bearing = np.where(driving, behind[:, None], goal_bearing)
                goal_radius = np.where(driving, sector_radius + cfg.collect_offset, goal_radius)

        # Collect: collect_offset behind the sector's furthest cow, seen from the GCM.
        pick = np.maximum(furthest, 0)
        goal_bearing = np.where(collecting, np.take_along_axis(cow_bearing, pick, 1), goal_bearing)
        goal_radius = np.where(collecting, sector_radius + cfg.collect_offset, goal_radius)

        goal_bearing, goal_radius = goal_bearing * mask, goal_radius * mask
        direction = np.stack([np.cos(goal_bearing), np.sin(goal_bearing)], axis=-1)
        goal = (centre[:, None, :] + goal_radius[..., None] * direction) * mask[..., None]
        return StrombomPlan(
            centre, bearing, gap_ccw, gap_cw, furthest, sector_radius, collecting, driving,
            goal_radius, goal_bearing, goal,
        )  # fmt: skip

    @staticmethod
    def _arc_slots(bearing: np.ndarray, mask: np.ndarray, behind: np.ndarray, arc: float) -> np.ndarray:
        """``(W, D)`` rad: each drone's bearing on the driving arc, ``arc`` wide and centred on ``behind``
        ``(W,)``, the drones spread evenly along it in the order of their bearings about the GCM (so that
        none crosses another); a lone drone takes ``behind`` itself."""
        W, D = bearing.shape
        offset = np.where(mask, _wrap(bearing - behind[:, None]), np.inf)
        rank = np.empty((W, D), dtype=np.int64)
        np.put_along_axis(rank, np.argsort(offset, axis=1, kind="stable"), np.arange(D)[None, :], axis=1)
        count = mask.sum(1, keepdims=True)
        step = np.where(count > 1, arc / np.maximum(count - 1, 1), 0.0)
        slot = behind[:, None] + np.where(count > 1, -0.5 * arc, 0.0) + rank * step
        return _wrap(slot) * mask

    def act(self, world: HerdingWorld) -> np.ndarray:
        """``(W, D, 2)`` m/s: polar steering to each drone's goal; 0 in padded slots."""
        cfg = self.config
        pos, mask, cows = world.drone_pos, world.drone_mask, world.cattle_pos
        target = world.goal_centre if world.has_goal else None
        plan = self.plan(pos, mask, cows, world.config.env.cattle.lattice_distance, target)
        self.last_plan = plan
        rel = pos - plan.centre[:, None, :]
        radius = np.sqrt((rel * rel).sum(-1))
        radial = np.where(radius[..., None] > _TINY, rel / np.maximum(radius, _TINY)[..., None], 0.0)
        # A drone on the GCM has no bearing: it leaves along its goal's bearing.
        goal_dir = np.stack([np.cos(plan.goal_bearing), np.sin(plan.goal_bearing)], axis=-1)
        radial = np.where(radius[..., None] > _TINY, radial, goal_dir)
        tangent = np.stack([-radial[..., 1], radial[..., 0]], axis=-1)  # counter-clockwise
        turn = _wrap(plan.goal_bearing - plan.bearing)
        velocity = cfg.gain * (
            (plan.goal_radius - radius)[..., None] * radial + (radius * turn)[..., None] * tangent
        )

        # Strombom's stop rule: near a cow, do not close on the nearest one.
        to_cows = cows[:, None, :, :] - pos[:, :, None, :]  # (W, D, n, 2)
        dist = np.sqrt((to_cows * to_cows).sum(-1))
        nearest = dist.argmin(-1)
        d_near = np.take_along_axis(dist, nearest[..., None], -1)[..., 0]
        u_near = np.take_along_axis(to_cows, nearest[..., None, None], 2)[:, :, 0, :]
        u_near = u_near / np.maximum(d_near, _TINY)[..., None]
        closing = (velocity * u_near).sum(-1)
        stop = (d_near < cfg.stop_distance) & (closing > 0)
        velocity = velocity - np.where(stop, closing, 0.0)[..., None] * u_near

        speed = np.sqrt((velocity * velocity).sum(-1, keepdims=True))
        velocity = velocity * np.minimum(1.0, cfg.max_speed / np.maximum(speed, _TINY))
        return velocity * mask[..., None]
