"""The rule-based CBF herder of Nguyen et al. (2024), reimplemented from its equations (docs/facts.md
section 4).

Agents: ``W`` worlds of ``D`` drone slots (``(W, D)`` active mask) around ``n`` cows. Action: planar
velocity commands ``(W, D, 2)`` in m/s for :meth:`HerdingWorld.step`. Each step:

1. **Nominal edge following** (double integrator): ``u_nom = k_v (v_des - v_i)`` with
   ``v_des = sum_j k_f f(||x_ij||) x_hat_ij + sum_k k_r f(||x_ik||; d_r) x_hat_ik`` over the drone's nearest
   cows ``j`` and nearest drones ``k``, ``x_ij = x_i - x_j`` and the attraction-repulsion law
   ``f(r) = -(1 - exp(-(r - d)/2))^3`` (zero at the desired distance ``d``). The drone-drone term is the
   same law with spacing ``d_r``; by default ``d_r`` spaces the drones evenly round the herd.
2. **Convergence detection**: a world has converged once every drone's nearest-animal distance has varied
   by less than a tolerance over a window.
3. **Leader selection and driving** (optional): after convergence the drone nearest the point behind the
   herd (seen from the target) leads; its nominal velocity is rotated by +-pi/2 to follow the herd's edge to
   that point, where it closes in and pushes the herd towards the target.
4. **QP safety filter**, one per active drone, over ``x = [u_x, u_y, omega, delta]``: minimise
   ``||u - u_nom||^2 + p_omega (omega - omega_0)^2 + p_delta delta^2`` subject to optimal-decay CBF rows
   ``-w^T u - s omega h - relax delta <= s L_f h`` (``h_dot + omega h >= 0``, ``s`` the drone's share):

   - minimum drone-drone and drone-animal distance as braking-distance CBFs (Wang, Ames, Egerstedt 2017)
     ``h = sqrt(2 A (||x_ij|| - D_s)) + x_hat_ij^T v_ij``, ``A = a_i + a_j`` between drones (each drone
     takes half, ``s = 1/2``) and ``A = a_i`` against a cow (the drone takes it all); hard rows;
   - maximum distance to the nearest other drone, ``h = sqrt(2 A (D - ||x_ij||)) - x_hat_ij^T v_ij``;
     a soft row (``relax = 1``);
   - input bounds ``|u| <= u_max`` and ``|v_i + tau u| <= v_max`` as inscribed regular polygons.

   A nominal command that meets every row is already the QP's optimum and is passed through unsolved;
   only the others go to the solver (:func:`herdctl.world.qp.solve_batch`). All rows of all drones of
   all worlds are built as NumPy arrays at once.

**Mapping onto the velocity-command interface.** The kinematic backend (``herdctl.world.drones``) follows
``dv/dt = (v_cmd - v) / tau`` with ``|dv/dt| <= a_max``, ``|v_cmd| <= v_max``. The command
``v_cmd = v + tau u`` therefore yields exactly the acceleration ``u`` as long as ``|u| <= a_max`` and
``|v + tau u| <= v_max``, which the polygon rows guarantee (``u_max <= a_max``). Every step is then one
semi-implicit Euler step of the double integrator the CBFs assume; the 60 Hz sample-and-hold is covered by
``safety.margin``. On another backend the same mapping is a first-order approximation.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from herdctl.control.base import Controller
from herdctl.control.config import CBFConfig
from herdctl.errors import ConfigError
from herdctl.world import HerdingWorld
from herdctl.world.barriers import TINY as _TINY
from herdctl.world.barriers import max_distance_barrier, min_distance_barrier
from herdctl.world.qp import solve_batch

_N_VARS = 4  # [u_x, u_y, omega, delta]


def attraction_repulsion(r: np.ndarray, d: np.ndarray | float, length_scale: float, cap: float) -> np.ndarray:
    """Nguyen et al.'s law ``f(r) = -(1 - exp(-(r - d)/length_scale))^3`` (docs/facts.md section 4), capped
    at ``cap`` from above: zero at ``r = d``, attraction towards -1 beyond, exponential repulsion inside.

    ``r`` and ``d`` broadcast; ``r = inf`` gives -1.
    """
    f = -((1.0 - np.exp(-(r - d) / length_scale)) ** 3)
    return np.minimum(f, cap)


def _unit(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(norm (...,), unit (..., 2))`` of planar vectors; the unit of a zero vector is zero."""
    r = np.sqrt((x * x).sum(-1))
    return r, x / np.maximum(r, _TINY)[..., None]


def _rotate_quarter(x: np.ndarray, sign: np.ndarray) -> np.ndarray:
    """``x (..., 2)`` rotated by ``sign * pi/2`` (``sign (...)`` of +-1)."""
    return np.stack([-sign * x[..., 1], sign * x[..., 0]], axis=-1)


@dataclass
class CBFStats:
    """Running counts since construction (QP problems are one per active drone per step)."""

    problems: int = 0  # QP problems posed
    solved: int = 0  # those whose nominal command broke a row, sent to the solver
    relaxed: int = 0  # infeasible with hard rows; solved again with every CBF row soft
    braked: int = 0  # infeasible even then; the drone brakes (u = -v / tau, clipped)


class CBFController(Controller):
    """Edge following with convergence detection, optional driving and a per-drone CBF-QP filter.

    :param config: the herder's parameters (``conf/controller/cbf.yaml``), validated here.

    :ivar converged: ``(W,)`` bool, True once a world's drones have converged round the herd.
    :ivar converged_step: ``(W,)`` control step of convergence (-1 before).
    :ivar leader: ``(W,)`` slot of the leading drone (-1 before convergence or with driving off).
    :ivar last_filtered: ``(W, D)`` bool, drones whose last command the QP changed.
    :ivar last_solution: ``(W, D, 4)`` the last QP solutions ``[u_x, u_y, omega, delta]`` (the nominal
        point ``[u_nom, omega_0, 0]`` where it passed unfiltered).
    :ivar stats: :class:`CBFStats`.
    :ivar tau: the drones' velocity time constant, s (set by :meth:`reset`).
    :ivar u_bound, v_bound: inner radii of the acceleration and command-speed polygons, m/s^2 and m/s.
    :ivar v_nominal: top speed of the nominal's desired velocity, m/s.
    """

    def __init__(self, config: CBFConfig | None = None) -> None:
        self.config = config if config is not None else CBFConfig()
        self.config.validate()
        self.stats = CBFStats()
        self._shape: tuple[int, int] = (0, 0)

    # -- lifecycle --------------------------------------------------------------------------------------
    def reset(self, world: HerdingWorld, worlds: np.ndarray | None = None) -> None:
        self._limits(world)
        if self._shape != (world.n_worlds, world.n_slots):
            self._allocate(world)
            worlds = None
        idx = np.arange(world.n_worlds) if worlds is None else np.asarray(worlds, dtype=np.int64).reshape(-1)
        self._history[idx] = np.nan
        self._recorded[idx] = 0
        self.converged[idx] = False
        self.converged_step[idx] = -1
        self.leader[idx] = -1
        self.last_filtered[idx] = False

    def _limits(self, world: HerdingWorld) -> None:
        """Take the bounds and the time constant from the world's drones, refusing bounds above theirs."""
        cfg = self.config
        drone = world.config.env.drone
        u_max = drone.max_acceleration if cfg.safety.max_acceleration is None else cfg.safety.max_acceleration
        v_max = drone.max_speed if cfg.safety.max_speed is None else cfg.safety.max_speed
        if u_max > drone.max_acceleration:
            raise ConfigError(
                f"controller.safety.max_acceleration={u_max!r} is out of range: allowed <= "
                f"env.drone.max_acceleration ({drone.max_acceleration} m/s^2)"
            )
        if u_max < cfg.safety.braking_acceleration:
            raise ConfigError(
                f"controller.safety.braking_acceleration={cfg.safety.braking_acceleration!r} is out of "
                f"range: allowed <= the acceleration bound ({u_max} m/s^2)"
            )
        if v_max > drone.max_speed:
            raise ConfigError(
                f"controller.safety.max_speed={v_max!r} is out of range: allowed <= env.drone.max_speed "
                f"({drone.max_speed} m/s)"
            )
        self.tau = drone.time_constant
        sides = cfg.safety.polygon_sides
        inner = np.cos(np.pi / sides)  # inscribed polygon: its inner circle has radius bound * cos(pi/S)
        angle = 2.0 * np.pi * np.arange(sides) / sides
        self._normals = np.stack([np.cos(angle), np.sin(angle)], axis=-1)  # (S, 2)
        self.u_bound = u_max * inner
        self.v_bound = v_max * inner
        # Below this speed a drone can brake at braking_acceleration in any direction without its command
        # v + tau u leaving the speed polygon: the nominal keeps to it.
        derived = self.v_bound - self.tau * cfg.safety.braking_acceleration
        self.v_nominal = derived if cfg.nominal.max_speed is None else min(cfg.nominal.max_speed, derived)
        if self.v_nominal <= 0:
            raise ConfigError(
                f"controller.safety.braking_acceleration={cfg.safety.braking_acceleration!r} is out of "
                f"range: allowed < {self.v_bound / self.tau:.3g} m/s^2 (speed bound x cos(pi/sides) / "
                "time_constant)"
            )
        self.cow_speed = world.config.env.cattle.max_speed
        q = cfg.qp
        self._hessian = 2.0 * np.diag([1.0, 1.0, q.decay_weight, q.slack_weight])

    def _allocate(self, world: HerdingWorld) -> None:
        """Allocate the per-world memory for ``W`` worlds of ``D`` slots."""
        window = max(1, round(self.config.convergence.window / world.dt))
        W, D = world.n_worlds, world.n_slots
        self._history = np.full((W, D, window), np.nan)
        self._recorded = np.zeros(W, dtype=np.int64)
        self.converged = np.zeros(W, dtype=bool)
        self.converged_step = np.full(W, -1, dtype=np.int64)
        self.leader = np.full(W, -1, dtype=np.int64)
        self.last_filtered = np.zeros((W, D), dtype=bool)
        self.last_solution = np.zeros((W, D, _N_VARS))
        self._shape = (W, D)

    # -- one control step -------------------------------------------------------------------------------
    def act(self, world: HerdingWorld) -> np.ndarray:
        """``(W, D, 2)`` velocity commands, m/s: the filtered accelerations mapped as ``v + tau u``."""
        if self._shape != (world.n_worlds, world.n_slots):
            raise RuntimeError("CBFController.act before reset(world): call reset once the world is reset")
        pos, vel, mask = world.drone_pos, world.drone_vel, world.drone_mask
        cows, cow_vel = world.cattle_pos, world.cattle_vel
        geo = StepGeometry(pos, vel, mask, cows, cow_vel)
        self._update_convergence(world, geo)
        u_nom = self.nominal(geo)
        u = self.filter(geo, u_nom)
        command = vel + self.tau * u
        return np.where(mask[..., None], command, 0.0)

    # -- 1-3: nominal control ---------------------------------------------------------------------------
    def nominal(self, geo: StepGeometry) -> np.ndarray:
        """``u_nom (W, D, 2)``, m/s^2: edge following, with the leader's driving once converged."""
        cfg = self.config.nominal
        W, D = geo.mask.shape
        standoff = np.full((W, D), cfg.animal_distance)
        drone_term = np.ones((W, D))
        drive = self.config.drive
        leading = np.zeros((W, D), dtype=bool)
        circling = np.zeros((W, D), dtype=bool)
        tangent = np.zeros((W, D, 2))
        if drive.enabled and (self.leader >= 0).any():
            leading, circling, tangent = self._driving(geo)
            standoff = np.where(leading & ~circling, drive.standoff, standoff)
            drone_term = np.where(leading, 0.0, 1.0)

        # Herd term over the nearest cows.
        k = min(cfg.animal_neighbours, geo.cow_dist.shape[-1])
        near = np.argpartition(geo.cow_dist, k - 1, axis=-1)[..., :k]
        r = np.take_along_axis(geo.cow_dist, near, axis=-1)  # (W, D, k)
        unit = np.take_along_axis(geo.cow_unit, near[..., None], axis=2)
        f = attraction_repulsion(r, standoff[..., None], cfg.length_scale, cfg.repulsion_cap)
        v_des = cfg.animal_gain * (f[..., None] * unit).sum(2)

        # Drone-drone term over the nearest other drones, spaced evenly round the herd by default.
        k = min(cfg.drone_neighbours, D - 1)
        if k > 0 and cfg.drone_gain > 0:
            spacing = self.drone_spacing(geo)  # (W,)
            near = np.argpartition(geo.drone_dist, k - 1, axis=-1)[..., :k]
            r = np.take_along_axis(geo.drone_dist, near, axis=-1)
            unit = np.take_along_axis(geo.drone_unit, near[..., None], axis=2)
            f = attraction_repulsion(r, spacing[:, None, None], cfg.length_scale, cfg.repulsion_cap)
            f = np.where(np.isfinite(r), f, 0.0)
            v_drones = cfg.drone_gain * (f[..., None] * unit).sum(2)
            if cfg.drone_term_tangential:
                # Edge following: drones push each other along the herd's edge only, the edge normal
                # taken as the direction from the nearest cow.
                normal = np.take_along_axis(geo.cow_unit, geo.cow_dist.argmin(-1)[..., None, None], axis=2)
                normal = normal[:, :, 0, :]
                v_drones -= (v_drones * normal).sum(-1, keepdims=True) * normal
            v_des += drone_term[..., None] * v_drones

        v_des = np.where(circling[..., None], v_des + drive.circle_speed * tangent, v_des)
        v_des = _clip_norm(v_des, self.v_nominal)
        # k_v tau <= 1 keeps v + tau u_nom between v and v_des, inside the speed polygon.
        u_nom = _clip_norm(cfg.velocity_gain * (v_des - geo.vel), self.u_bound)
        return u_nom * geo.mask[..., None]

    def drone_spacing(self, geo: StepGeometry) -> np.ndarray:
        """Desired drone spacing ``d_r (W,)``, m: fixed, or ``2 pi (R_herd + d) / N`` clipped."""
        cfg = self.config.nominal
        W = geo.mask.shape[0]
        if cfg.drone_spacing is not None:
            return np.full(W, cfg.drone_spacing)
        ring = 2.0 * np.pi * (geo.herd_range + cfg.animal_distance) / np.maximum(geo.mask.sum(1), 1)
        return np.clip(ring, cfg.drone_spacing_min, cfg.drone_spacing_max)

    def _update_convergence(self, world: HerdingWorld, geo: StepGeometry) -> None:
        """Record each drone's nearest-animal distance; mark worlds whose spread over the window is small
        and pick their leader."""
        window = self._history.shape[-1]
        slot = self._recorded % window
        W = geo.mask.shape[0]
        self._history[np.arange(W), :, slot] = geo.cow_dist.min(-1)
        self._recorded += 1
        open_ = np.flatnonzero(~self.converged & (self._recorded >= window))
        if open_.size == 0:
            return
        hist = self._history[open_]
        spread = hist.max(-1) - hist.min(-1)  # (k, D)
        spread = np.where(geo.mask[open_], spread, 0.0)
        done = open_[(spread < self.config.convergence.tolerance).all(-1)]
        if done.size == 0:
            return
        self.converged[done] = True
        self.converged_step[done] = world.steps[done]
        if self.config.drive.enabled:
            error = self._bearing_error(geo)[done]  # (k, D)
            self.leader[done] = np.where(geo.mask[done], np.abs(error), np.inf).argmin(-1)

    def _bearing_error(self, geo: StepGeometry) -> np.ndarray:
        """``(W, D)`` signed angle, rad, from each drone's bearing (seen from the herd centroid) to the
        bearing of the point behind the herd, away from the target."""
        back = geo.herd_centre - np.asarray(self.config.drive.target, dtype=float)  # (W, 2)
        rel = geo.pos - geo.herd_centre[:, None, :]
        cross = rel[..., 0] * back[:, None, 1] - rel[..., 1] * back[:, None, 0]
        dot = (rel * back[:, None, :]).sum(-1)
        return np.arctan2(cross, dot)

    def _driving(self, geo: StepGeometry) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(leading, circling, tangent)``: the leader mask ``(W, D)``, whether it is still rotating round
        to the back ``(W, D)``, and its unit edge tangent ``(W, D, 2)`` (its outward direction from the herd
        rotated by +-pi/2, the sign that shortens its way to the back)."""
        W, D = geo.mask.shape
        leading = np.zeros((W, D), dtype=bool)
        has = self.leader >= 0
        leading[np.flatnonzero(has), self.leader[has]] = True
        error = self._bearing_error(geo)
        circling = leading & (np.abs(error) > self.config.drive.bearing_tolerance)
        _, outward = _unit(geo.pos - geo.herd_centre[:, None, :])
        tangent = _rotate_quarter(outward, np.sign(error))
        return leading, circling, tangent

    # -- 4: the QP safety filter -----------------------------------------------------------------------
    def constraints(self, geo: StepGeometry) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The rows of every drone's QP, ``A x <= b`` with ``x = [u_x, u_y, omega, delta]``.

        :return: ``(A, b, hard)``: ``(W, D, m, 4)``, ``(W, D, m)`` and ``(m,)`` bool marking the CBF rows that
            are hard (minimum distances). Rows of missing neighbours are ``0 <= 1``.
        """
        cfg = self.config.safety
        W, D = geo.mask.shape
        a_brake = cfg.braking_acceleration
        blocks_a: list[np.ndarray] = []
        blocks_b: list[np.ndarray] = []
        hard: list[np.ndarray] = []

        # Minimum drone-drone distance, each drone taking half of the pair's constraint.
        k = min(cfg.drone_neighbours, D - 1)
        near = np.argpartition(geo.drone_dist, k - 1, axis=-1)[..., :k]
        r = np.take_along_axis(geo.drone_dist, near, axis=-1)
        unit = np.take_along_axis(geo.drone_unit, near[..., None], axis=2)
        rel_v = geo.vel[:, :, None, :] - np.take_along_axis(geo.vel[:, None, :, :], near[..., None], axis=2)
        a, b = _min_distance_rows(r, unit, rel_v, cfg.drone_distance + cfg.margin, 2.0 * a_brake, 0.5)
        blocks_a.append(a)
        blocks_b.append(b)
        hard.append(np.ones(k, dtype=bool))

        # Minimum drone-animal distance, the drone taking it all.
        k = min(cfg.animal_neighbours, geo.cow_dist.shape[-1])
        near = np.argpartition(geo.cow_dist, k - 1, axis=-1)[..., :k]
        r = np.take_along_axis(geo.cow_dist, near, axis=-1)
        unit = np.take_along_axis(geo.cow_unit, near[..., None], axis=2)
        # Robust to the cow's heading: it is taken to come straight at the drone at its top speed.
        rel_v = geo.vel[:, :, None, :] - self.cow_speed * unit
        a, b = _min_distance_rows(r, unit, rel_v, cfg.animal_distance + cfg.margin, a_brake, 1.0)
        blocks_a.append(a)
        blocks_b.append(b)
        hard.append(np.ones(k, dtype=bool))

        # Maximum distance to the nearest other drone (soft).
        near = geo.drone_dist.argmin(-1)[..., None]  # (W, D, 1)
        r = np.take_along_axis(geo.drone_dist, near, axis=-1)
        unit = np.take_along_axis(geo.drone_unit, near[..., None], axis=2)
        rel_v = geo.vel[:, :, None, :] - np.take_along_axis(geo.vel[:, None, :, :], near[..., None], axis=2)
        a, b = _max_distance_rows(r, unit, rel_v, cfg.max_drone_distance, 2.0 * a_brake)
        blocks_a.append(a)
        blocks_b.append(b)
        hard.append(np.zeros(1, dtype=bool))

        # Input bounds: |u| <= u_max and |v + tau u| <= v_max as inscribed polygons.
        sides = self._normals.shape[0]
        a = np.zeros((W, D, 2 * sides, _N_VARS))
        a[:, :, :sides, :2] = self._normals
        a[:, :, sides:, :2] = self.tau * self._normals
        b = np.empty((W, D, 2 * sides))
        b[:, :, :sides] = self.u_bound
        b[:, :, sides:] = self.v_bound - geo.vel @ self._normals.T
        blocks_a.append(a)
        blocks_b.append(b)
        hard.append(np.zeros(2 * sides, dtype=bool))
        return np.concatenate(blocks_a, axis=2), np.concatenate(blocks_b, axis=2), np.concatenate(hard)

    def filter(self, geo: StepGeometry, u_nom: np.ndarray) -> np.ndarray:
        """The safe accelerations ``u (W, D, 2)``, m/s^2: each active drone's QP solution."""
        q = self.config.qp
        A, b, hard = self.constraints(geo)
        x0 = np.zeros(u_nom.shape[:2] + (_N_VARS,))
        x0[..., :2] = u_nom
        x0[..., 2] = q.decay_rate
        meets = (np.einsum("wdmk,wdk->wdm", A, x0) <= b + q.tolerance).all(-1)
        todo = geo.mask & ~meets
        self.last_filtered = todo
        self.last_solution = x0
        self.stats.problems += int(geo.mask.sum())
        u = u_nom.copy()
        if not todo.any():
            return u
        w_idx, d_idx = np.nonzero(todo)
        linear = -self._hessian.diagonal() * x0[w_idx, d_idx]  # f = -H x0: the cost is 0.5|x - x0|_H^2
        rows, upper = A[w_idx, d_idx], b[w_idx, d_idx]
        x, ok = solve_batch(self._hessian, linear, rows, upper)
        self.stats.solved += len(w_idx)
        if not ok.all():
            # Infeasible with hard minimum distances (conflicting neighbours, say): let every CBF row
            # relax through delta, still at the slack's price; the input bounds stay hard.
            bad = np.flatnonzero(~ok)
            soft_rows = rows[bad].copy()
            cbf = np.zeros(hard.shape, dtype=bool)
            cbf[: hard.size - 2 * self._normals.shape[0]] = True
            soft_rows[:, cbf, 3] = -1.0
            x_soft, ok_soft = solve_batch(self._hessian, linear[bad], soft_rows, upper[bad])
            x[bad] = x_soft
            self.stats.relaxed += len(bad)
            still = bad[~ok_soft]
            if still.size:
                v = geo.vel[w_idx[still], d_idx[still]]
                x[still, :2] = _clip_norm(-v / self.tau, self.u_bound)
                self.stats.braked += still.size
        u[w_idx, d_idx] = x[:, :2]
        x0[w_idx, d_idx] = x
        return u


class StepGeometry:
    """Pairwise geometry of one step, computed once: drone-cow and drone-drone distances and units.

    Attributes (``W`` worlds, ``D`` slots, ``n`` cows): ``pos``, ``vel`` ``(W, D, 2)``; ``mask (W, D)``;
    ``cows``, ``cow_vel`` ``(W, n, 2)``; ``cow_dist (W, D, n)`` and ``cow_unit (W, D, n, 2)`` of
    ``x_i - q_j``; ``drone_dist (W, D, D)`` (inf for self and inactive pairs) and ``drone_unit
    (W, D, D, 2)`` of ``x_i - x_k``; ``herd_centre (W, 2)``; ``herd_range (W,)``, m.
    """

    def __init__(
        self, pos: np.ndarray, vel: np.ndarray, mask: np.ndarray, cows: np.ndarray, cow_vel: np.ndarray
    ) -> None:
        self.pos, self.vel, self.mask, self.cows, self.cow_vel = pos, vel, mask, cows, cow_vel
        self.cow_dist, self.cow_unit = _unit(pos[:, :, None, :] - cows[:, None, :, :])
        dist, self.drone_unit = _unit(pos[:, :, None, :] - pos[:, None, :, :])
        D = mask.shape[1]
        pair = mask[:, :, None] & mask[:, None, :] & ~np.eye(D, dtype=bool)
        self.drone_dist = np.where(pair, dist, np.inf)
        self.herd_centre = cows.mean(1)
        self.herd_range = _unit(cows - self.herd_centre[:, None, :])[0].max(-1)


def _clip_norm(x: np.ndarray, bound: float) -> np.ndarray:
    """Planar vectors ``(..., 2)`` scaled down to norm at most ``bound``."""
    r = np.sqrt((x * x).sum(-1, keepdims=True))
    return x * np.minimum(1.0, bound / np.maximum(r, _TINY))


def _min_distance_rows(
    r: np.ndarray, unit: np.ndarray, rel_v: np.ndarray, distance: float, accel: float, share: float
) -> tuple[np.ndarray, np.ndarray]:
    """Braking-distance CBF rows for a minimum distance (Wang, Ames, Egerstedt 2017;
    :func:`herdctl.world.barriers.min_distance_barrier`).

    ``h = sqrt(2 A (r - D_s)) + x_hat^T v_ij`` with ``x = x_i - x_j``; its derivative is
    ``h_dot = x_hat^T (u_i - u_j) + (|v_ij|^2 - (x_hat^T v_ij)^2) / r
    + A x_hat^T v_ij / sqrt(2 A (r - D_s))``, and drone ``i`` takes ``share`` of ``h_dot + omega h >= 0``:
    ``-x_hat^T u_i - share h omega <= share L_f h``.

    :param r: ``(W, D, k)`` distances (inf where there is no neighbour: the row becomes ``0 <= 1``).
    :param unit: ``(W, D, k, 2)`` unit vectors ``x_hat``; rel_v: ``(W, D, k, 2)`` relative velocities
        ``v_ij``.
    :param distance: ``D_s``, m; accel: ``A``, m/s^2; share: of the pair's constraint, (0, 1].

    :return: ``(A (W, D, k, 4), b (W, D, k))``.
    """
    valid = np.isfinite(r)
    r = np.where(valid, r, 1.0)
    closing = (unit * rel_v).sum(-1)
    h, lie_f = min_distance_barrier(r, closing, (rel_v * rel_v).sum(-1), distance, accel)
    a = np.zeros(r.shape + (_N_VARS,))
    a[..., :2] = -unit
    a[..., 2] = -share * h
    a = np.where(valid[..., None], a, 0.0)
    b = np.where(valid, share * lie_f, 1.0)
    return a, b


def _max_distance_rows(
    r: np.ndarray, unit: np.ndarray, rel_v: np.ndarray, distance: float, accel: float
) -> tuple[np.ndarray, np.ndarray]:
    """Soft braking-distance CBF rows for a maximum distance
    (:func:`herdctl.world.barriers.max_distance_barrier`).

    ``h = sqrt(2 A (D - r)) - x_hat^T v_ij``;
    ``h_dot = -x_hat^T (u_i - u_j) - (|v_ij|^2 - (x_hat^T v_ij)^2) / r - A x_hat^T v_ij / sqrt(2 A (D - r))``.
    Drone ``i`` takes the whole constraint (``u_j`` taken as 0), relaxed by ``delta``:
    ``x_hat^T u_i - h omega - delta <= L_f h``. Shapes as :func:`_min_distance_rows`.
    """
    valid = np.isfinite(r)
    r = np.where(valid, r, 1.0)
    closing = (unit * rel_v).sum(-1)
    h, lie_f = max_distance_barrier(r, closing, (rel_v * rel_v).sum(-1), distance, accel)
    a = np.zeros(r.shape + (_N_VARS,))
    a[..., :2] = unit
    a[..., 2] = -h
    a[..., 3] = -1.0
    a = np.where(valid[..., None], a, 0.0)
    b = np.where(valid, lie_f, 1.0)
    return a, b
