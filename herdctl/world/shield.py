"""The safety shield: every controller's velocity commands, changed as little as keeps the drones apart.

Card:
    applies to: the planar velocity commands ``(W, D, 2)`` of any controller (learned, CBF, random, rush),
        in :meth:`herdctl.world.HerdingWorld.step`, on both backends, in training and in evaluation.
    presets: ``shield=off`` (no barrier), ``shield=drones`` (drone-drone barriers), ``shield=full``
        (drone-drone and drone-cow); schema :class:`herdctl.config.schema.ShieldConfig`.
    decentralised: drone ``i`` uses only what it senses within ``sensing_range``: the positions and
        velocities of the drones there and the positions of the cows there, one barrier each.
    out: the filtered commands and a :class:`ShieldReport` (per drone: changed, size of the change,
        infeasible) of the step.

**Barriers.** The drones follow a command ``v_cmd`` with a lag: the kinematic backend accelerates at
``a = (v_cmd - v) / tau`` (``env.drone.time_constant``) with ``|a| <= a_max``
(``env.drone.max_acceleration``), and the pybullet backend's PID was fitted to that response. A barrier
on the command alone lets a drone that is told to stop coast into its neighbour, so the shield keeps
braking-distance barriers on the acceleration (:func:`herdctl.world.barriers.min_distance_barrier`;
Wang, Ames and Egerstedt 2017): for a neighbour ``j`` at ``x = x_i - x_j``, ``x_hat = x / |x|``,

    h = sqrt(2 A (|x| - D)) + x_hat^T v_ij >= 0,    required:  h_dot + alpha h >= 0,

``D`` the minimum distance plus ``margin``, ``alpha`` the ``decay_rate``. Between two drones ``A = 2 a``
(both brake at ``a = braking_acceleration``) and each drone takes half of the condition, as its neighbour
runs the same shield; against a cow ``A = a``, the drone takes it all, and the cow is taken to run
straight at the drone at ``cow_speed`` (its top speed). Each barrier is a half-plane in the command:
``x_hat^T a_i >= -share (L_f h + alpha h)`` with ``a_i = (v_cmd - v_i) / tau``.

**The QP.** The command the drone would fly this step, ``u_ref`` (the command clipped to the speed bound,
then to what the acceleration bound reaches from ``v_i``: exactly what the backend does with it), is
checked against every barrier. A command that meets them all passes unchanged. For the others the shield
solves, per drone,

    minimise |u - u_ref|^2   subject to the barriers,  |u| <= v_max,  |u - v_i| <= tau a_max,

the last two the speed and acceleration bounds, so that the backend realises ``u`` exactly. Two solvers
(``shield.solver``): ``exact`` projects by exact enumeration, the bounds as discs, in one loop over every
drone of every world compiled with numba (:mod:`herdctl.world.shield_kernel`, barriers included);
``daqp`` solves one drone at a time with DAQP (:func:`herdctl.world.qp.solve_batch`, the bounds as
inscribed ``polygon_sides``-gons), on barriers built in NumPy (:meth:`Shield.filter_batched`). The same
batched path with the batched enumeration (:func:`herdctl.world.qp.project_planar`) is the reference the
compiled loop is tested against, bit for bit.

**Infeasible.** Barriers that no command within the bounds can meet (a drone squeezed between a cow and
a drone, or between two drones, or already too close when the shield came on) get a stated fallback
(:meth:`Shield.relax`): the drone-drone barriers are relaxed by the least common amount (m/s of command)
that makes the QP feasible with the cow barriers hard, or, where the cow barriers alone conflict, all
barriers are; the relaxed QP is solved. The drone is flagged ``infeasible``. With ``solver=exact`` the
compiled loop does the same per drone (:func:`herdctl.world.shield_kernel.shield_step`), the least
relaxation found by its own active-set solver instead of DAQP.
"""

from __future__ import annotations

from types import ModuleType
from typing import NamedTuple

import numpy as np

from herdctl.config.schema import DroneConfig, ShieldConfig
from herdctl.world.barriers import TINY, min_distance_barrier
from herdctl.world.drones import clip_speed
from herdctl.world.qp import project_planar, solve_batch

_DRONE_SHARE = 0.5  # of a drone-drone barrier, each drone's part (both drones run the shield)
_COW_SHARE = 1.0  # a cow does not take part: the drone meets the whole barrier
_RELAX_SLACK = 1e-7  # m/s, added to the least relaxation DAQP finds (it meets its rows to about 1e-8)
_RELAX_WEIGHT = 1e-6  # of |u - u_ref|^2 beside t^2 in the least-relaxation QP: makes it strictly convex


def _kernel() -> ModuleType:
    """:mod:`herdctl.world.shield_kernel`, imported on first use: importing numba takes about 0.8 s, which
    a command that never steps a shielded world (``herdctl --help``, a report) should not pay."""
    from herdctl.world import shield_kernel

    return shield_kernel


class ShieldReport(NamedTuple):
    """What the shield did in one step, per drone slot ``(W, D)`` (False / 0 in padded slots).

    :param changed: bool, the drone's command was changed.
    :param change: ``|v_out - u_ref|``, m/s: how far the command was moved (0 where unchanged).
    :param infeasible: bool, no command met every barrier within the bounds: the fallback flew instead.
    """

    changed: np.ndarray
    change: np.ndarray
    infeasible: np.ndarray

    @staticmethod
    def zeros(n_worlds: int, n_slots: int) -> ShieldReport:
        """A report of a step in which the shield did nothing."""
        shape = (n_worlds, n_slots)
        return ShieldReport(np.zeros(shape, dtype=bool), np.zeros(shape), np.zeros(shape, dtype=bool))


class BarrierRows(NamedTuple):
    """The half-planes ``normal^T u <= offset`` of ``F`` drones' barriers (``m`` rows each).

    :param nx, ny: ``(F, m)`` the components of ``-x_hat`` of each barrier (a unit vector; 0 where invalid).
    :param offset: ``(F, m)`` m/s (inf where invalid).
    :param valid: ``(F, m)`` bool, a neighbour is sensed in that row.
    :param cow: ``(F, m)`` bool, the row is a drone-cow barrier (else drone-drone).
    """

    nx: np.ndarray
    ny: np.ndarray
    offset: np.ndarray
    valid: np.ndarray
    cow: np.ndarray

    def take(self, idx: np.ndarray) -> BarrierRows:
        """The rows of the drones ``idx``."""
        return BarrierRows(*(a[idx] for a in self))

    def compact(self) -> BarrierRows:
        """The same rows, the valid ones first and the columns no drone uses dropped (fewer candidates)."""
        r, c = np.nonzero(self.valid)
        rows = (self.nx[r, c], self.ny[r, c], self.offset[r, c])
        return _scatter(self.valid.shape[0], r, rows, self.cow[r, c])

    def breach(self, ux: np.ndarray, uy: np.ndarray) -> np.ndarray:
        """``(F, m)`` how far the commands ``(ux, uy)`` ``(F,)`` break each row, m/s (-inf where invalid)."""
        return np.where(self.valid, self.nx * ux[:, None] + self.ny * uy[:, None] - self.offset, -np.inf)


def _scatter(
    count: int, owner: np.ndarray, rows: tuple[np.ndarray, ...], cow: bool | np.ndarray
) -> BarrierRows:
    """Per-pair rows ``(nx, ny, offset)`` ``(k,)`` of drones ``owner (k,)`` (sorted, as ``np.nonzero`` gives
    them), drone-cow where ``cow`` (one flag or ``(k,)``), laid out as ``(count, widest)`` blocks, each
    drone's rows first (the rest invalid, not cow)."""
    counts = np.bincount(owner, minlength=count)
    width = int(counts.max()) if owner.size else 0
    column = np.arange(owner.size) - (np.cumsum(counts) - counts)[owner]
    shape = (count, width)
    out = BarrierRows(
        np.zeros(shape), np.zeros(shape), np.full(shape, np.inf), np.zeros(shape, bool), np.zeros(shape, bool)
    )
    for target, source in zip(out[:3], rows, strict=True):
        target[owner, column] = source
    out.valid[owner, column] = True
    out.cow[owner, column] = cow
    return out


class Shield:
    """The safety shield of a world's drones (see the module docstring).

    :param config: the shield's parameters (``shield``); validated by the world's config.
    :param drone: the drones' limits and response (``env.drone``).
    :param cow_top_speed: the cows' top speed, m/s (``env.cattle.max_speed``), used unless
        ``config.cow_speed`` is set.

    :ivar problems: drone-steps checked since construction.
    :ivar solved: those whose command broke a barrier and went to the QP.
    :ivar infeasible: those whose QP was infeasible (the fallback flew).
    """

    def __init__(self, config: ShieldConfig, drone: DroneConfig, cow_top_speed: float) -> None:
        self.config = config
        self.max_speed = drone.max_speed
        self.tau = drone.time_constant
        self.reach = drone.time_constant * drone.max_acceleration  # m/s, |v_cmd - v| the bound allows
        self.cow_speed = cow_top_speed if config.cow_speed is None else config.cow_speed
        sides = config.polygon_sides
        angle = 2.0 * np.pi * np.arange(sides) / sides
        self._polygon = np.stack([np.cos(angle), np.sin(angle)], axis=-1)  # (S, 2)
        self._inner = float(np.cos(np.pi / sides))  # inner radius of an inscribed polygon / its radius
        self.problems = 0
        self.solved = 0
        self.infeasible = 0

    # -- the step ----------------------------------------------------------------------------------------
    def filter(
        self,
        command: np.ndarray,
        position: np.ndarray,
        velocity: np.ndarray,
        mask: np.ndarray,
        cattle: np.ndarray,
    ) -> tuple[np.ndarray, ShieldReport]:
        """The shielded commands ``(W, D, 2)`` (a new array) and what the shield did.

        With ``solver=exact`` the barriers, the QPs and the infeasible drones' fallback run in the compiled
        per-drone loop (:func:`herdctl.world.shield_kernel.shield_step`), which gives the same bits as
        :meth:`filter_batched` wherever the QP is feasible, and the fallback's commands to within 1e-5 m/s
        (:meth:`relax` takes its least relaxation from DAQP, the loop from its own active-set solver: on
        rush in the herd they differ by at most 5e-11 m/s, on crowded random geometries 1e-6); with
        ``daqp``, :meth:`filter_batched` solves them with DAQP.

        :param command: ``(W, D, 2)`` the controller's velocity commands, m/s.
        :param position: ``(W, D, 2)`` drone positions, m.
        :param velocity: ``(W, D, 2)`` drone velocities, m/s.
        :param mask: ``(W, D)`` bool, the drones that fly (the others are neither shielded nor obstacles).
        :param cattle: ``(W, n, 2)`` cow positions, m.
        """
        if self.config.solver != "exact":
            return self.filter_batched(command, position, velocity, mask, cattle)
        cfg = self.config
        mask = np.ascontiguousarray(mask, dtype=bool)
        position = np.ascontiguousarray(position, dtype=float)
        velocity = np.ascontiguousarray(velocity, dtype=float)
        cattle = np.ascontiguousarray(cattle, dtype=float)
        masked = np.array(command, dtype=float) * mask[..., None]
        kernel = _kernel()
        # Scalars as float (an int from a YAML file would make numba compile another version of the loop).
        params = (
            self.max_speed,
            self.reach,
            cfg.sensing_range,
            cfg.drone_distance + cfg.margin,
            2.0 * cfg.braking_acceleration,
            self.tau * _DRONE_SHARE,
            cfg.cow_distance + cfg.margin,
            cfg.braking_acceleration,
            self.tau * _COW_SHARE,
            self.cow_speed,
            cfg.decay_rate,
            cfg.tolerance,
        )
        out, status, change = kernel.shield_step(
            masked,
            position,
            velocity,
            mask,
            cattle,
            bool(cfg.drones),
            bool(cfg.cattle),
            *map(float, params),
            self._polygon,
            self._inner,
            _RELAX_WEIGHT,
            _RELAX_SLACK,
        )
        self.problems += int(np.count_nonzero(mask))
        self.solved += int(np.count_nonzero(status))
        report = ShieldReport(status != kernel.UNCHANGED, change, status == kernel.INFEASIBLE)
        self.infeasible += int(np.count_nonzero(report.infeasible))
        return out, report

    def filter_batched(
        self,
        command: np.ndarray,
        position: np.ndarray,
        velocity: np.ndarray,
        mask: np.ndarray,
        cattle: np.ndarray,
    ) -> tuple[np.ndarray, ShieldReport]:
        """:meth:`filter` with every drone of every world at once in NumPy arrays (the rows padded to the
        widest drone's), the QPs solved by ``solver``: the path of ``solver=daqp``, and with ``exact`` the
        reference the compiled loop is tested against (same arguments and results as :meth:`filter`)."""
        out = np.array(command, dtype=float) * mask[..., None]
        report = ShieldReport.zeros(*mask.shape)
        fw, fd = np.nonzero(mask)
        self.problems += fw.size
        if fw.size == 0:
            return out, report
        vel = velocity[fw, fd]
        u_ref = self.reference(out[fw, fd], vel)
        rows = self.barrier_rows(position, velocity, mask, cattle, fw, fd)
        todo = np.flatnonzero(
            rows.breach(u_ref[:, 0], u_ref[:, 1]).max(-1, initial=-np.inf) > self.config.tolerance
        )
        if todo.size == 0:
            return out, report
        self.solved += todo.size
        u, feasible = self.solve(u_ref[todo], vel[todo], rows.take(todo))
        bad = np.flatnonzero(~feasible)
        if bad.size:
            u[bad] = self.relax(u_ref[todo[bad]], vel[todo[bad]], rows.take(todo[bad]))
            self.infeasible += bad.size
        w, d = fw[todo], fd[todo]
        out[w, d] = u
        report.changed[w, d] = True
        miss = u - u_ref[todo]
        report.change[w, d] = np.sqrt(miss[:, 0] ** 2 + miss[:, 1] ** 2)
        report.infeasible[w, d] = ~feasible
        return out, report

    def reference(self, command: np.ndarray, velocity: np.ndarray) -> np.ndarray:
        """``u_ref (F, 2)``: the command as the backend flies it this step, clipped to the speed bound and
        to ``|u - v| <= tau a_max``."""
        target = clip_speed(command, self.max_speed)
        return velocity + clip_speed(target - velocity, self.reach)

    # -- barriers ----------------------------------------------------------------------------------------
    def barrier_rows(
        self,
        position: np.ndarray,
        velocity: np.ndarray,
        mask: np.ndarray,
        cattle: np.ndarray,
        fw: np.ndarray,
        fd: np.ndarray,
        prune: bool = True,
    ) -> BarrierRows:
        """The barrier half-planes of the flying drones ``(fw, fd)`` (``(F,)`` world and slot indices): one
        row per sensed drone when ``drones`` is on, then one per sensed cow when ``cattle`` is on, each
        drone's rows first in its block (as wide as the most any drone senses; the rest invalid).

        With ``prune``, a barrier whose half-plane holds the drone's whole acceleration disc
        (``|u - v_i| <= tau a_max``) is left out: every command the drone can fly meets it, so it can
        neither be broken nor be active in the QP. Most sensed barriers are such, most of the time.
        """
        cfg = self.config
        F = fw.size
        px, py = position[fw, fd, 0], position[fw, fd, 1]  # (F,)
        vx, vy = velocity[fw, fd, 0], velocity[fw, fd, 1]
        reach_sq = cfg.sensing_range**2
        blocks: list[BarrierRows] = []
        if cfg.drones:
            dx = px[:, None] - position[fw, :, 0]  # (F, D): x_i - x_j
            dy = py[:, None] - position[fw, :, 1]
            sensed = mask[fw] & (dx * dx + dy * dy < reach_sq)
            sensed[np.arange(F), fd] = False
            i, j = np.nonzero(sensed)
            dx, dy = dx[i, j], dy[i, j]
            wx = vx[i] - velocity[fw[i], j, 0]
            wy = vy[i] - velocity[fw[i], j, 1]
            accel = 2.0 * cfg.braking_acceleration
            rows = self._rows(dx, dy, wx, wy, vx[i], vy[i], cfg.drone_distance, accel, _DRONE_SHARE)
            blocks.append(self._block(F, i, rows, vx, vy, prune, cow=False))
        if cfg.cattle:
            dx = px[:, None] - cattle[fw, :, 0]  # (F, n)
            dy = py[:, None] - cattle[fw, :, 1]
            i, j = np.nonzero(dx * dx + dy * dy < reach_sq)
            dx, dy = dx[i, j], dy[i, j]
            # The cow is taken to run straight at the drone at cow_speed: v_j = cow_speed x_hat.
            speed = self.cow_speed / np.maximum(np.sqrt(dx * dx + dy * dy), TINY)
            wx, wy = vx[i] - dx * speed, vy[i] - dy * speed
            rows = self._rows(
                dx, dy, wx, wy, vx[i], vy[i], cfg.cow_distance, cfg.braking_acceleration, _COW_SHARE
            )
            blocks.append(self._block(F, i, rows, vx, vy, prune, cow=True))
        if not blocks:
            return _scatter(F, np.zeros(0, dtype=np.int64), (np.zeros(0),) * 3, cow=False)
        return BarrierRows(*(np.concatenate(parts, axis=1) for parts in zip(*blocks, strict=True)))

    def _block(
        self,
        count: int,
        owner: np.ndarray,
        rows: tuple[np.ndarray, np.ndarray, np.ndarray],
        vx: np.ndarray,
        vy: np.ndarray,
        prune: bool,
        cow: bool,
    ) -> BarrierRows:
        """One kind of barrier's per-pair rows as a block, without the redundant ones if ``prune``."""
        if prune:
            nx, ny, offset = rows
            keep = nx * vx[owner] + ny * vy[owner] + self.reach > offset
            owner, rows = owner[keep], (nx[keep], ny[keep], offset[keep])
        return _scatter(count, owner, rows, cow)

    def _rows(
        self,
        dx: np.ndarray,
        dy: np.ndarray,
        wx: np.ndarray,
        wy: np.ndarray,
        vx: np.ndarray,
        vy: np.ndarray,
        distance: float,
        accel: float,
        share: float,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(nx, ny, offset)`` of one kind of barrier over ``k`` sensed pairs: the vectors ``x_i - x_j``
        ``(dx, dy)``, the relative velocities ``v_i - v_j`` ``(wx, wy)`` and drone ``i``'s own velocity
        ``(vx, vy)``, each ``(k,)``.

        ``x_hat^T (u - v_i) / tau >= -share (L_f h + alpha h)`` becomes
        ``-x_hat^T u <= -x_hat^T v_i + tau share (L_f h + alpha h)``.
        """
        r = np.sqrt(dx * dx + dy * dy)
        apart = r > TINY
        inv = 1.0 / np.where(apart, r, 1.0)
        # Two at one point (a collision already): the direction is arbitrary, the barrier's row still a unit.
        ux, uy = np.where(apart, dx * inv, 1.0), np.where(apart, dy * inv, 0.0)
        closing = ux * wx + uy * wy
        h, lie_f = min_distance_barrier(r, closing, wx * wx + wy * wy, distance + self.config.margin, accel)
        slack = (self.tau * share) * (lie_f + self.config.decay_rate * h)
        return -ux, -uy, slack - (ux * vx + uy * vy)

    # -- the QP and its fallback ------------------------------------------------------------------------
    def solve(self, u_ref: np.ndarray, vel: np.ndarray, rows: BarrierRows) -> tuple[np.ndarray, np.ndarray]:
        """``(u (P, 2), feasible (P,))``: each problem's QP solution (``u_ref`` where infeasible), with the
        configured solver."""
        rows = rows.compact()
        if self.config.solver == "daqp":
            return self._solve_daqp(u_ref, vel, rows)  # exact (and the fallback of exact): project_planar
        P = u_ref.shape[0]
        centres = np.stack([np.zeros((P, 2)), vel], axis=1)
        radii = np.broadcast_to(np.array([self.max_speed, self.reach]), (P, 2))
        normals = np.stack([rows.nx, rows.ny], axis=-1)
        return project_planar(u_ref, normals, rows.offset, rows.valid, centres, radii, self.config.tolerance)

    def _solve_daqp(
        self, u_ref: np.ndarray, vel: np.ndarray, rows: BarrierRows
    ) -> tuple[np.ndarray, np.ndarray]:
        """DAQP on the same problem, the speed and acceleration discs as inscribed polygons."""
        P, m = rows.offset.shape
        S = self._polygon.shape[0]
        A = np.zeros((P, m + 2 * S, 2))
        b = np.empty((P, m + 2 * S))
        A[:, :m, 0] = np.where(rows.valid, rows.nx, 0.0)
        A[:, :m, 1] = np.where(rows.valid, rows.ny, 0.0)
        b[:, :m] = np.where(rows.valid, rows.offset, 1.0)
        A[:, m : m + S] = self._polygon
        b[:, m : m + S] = self.max_speed * self._inner
        A[:, m + S :] = self._polygon
        b[:, m + S :] = self.reach * self._inner + vel @ self._polygon.T
        return solve_batch(2.0 * np.eye(2), -2.0 * u_ref, A, b)

    def relax(self, u_ref: np.ndarray, vel: np.ndarray, rows: BarrierRows) -> np.ndarray:
        """The fallback of infeasible problems ``(P, 2)``, by priority:

        1. if the cow barriers alone are feasible, they stay hard and the drone barriers are relaxed by the
           same least amount ``t`` (m/s of command) that makes the QP feasible: a drone-drone barrier keeps
           0.4 m more than a collision needs (0.6 against 0.2 m by default) and the neighbour's own shield
           backs off, while a cow's keeps 0.1 m more than ``eval.min_cow_distance`` and the cow does not;
        2. otherwise every barrier is relaxed by the same least amount.

        The relaxed QP is then solved, so the drone flies the command nearest to ``u_ref`` among those that
        break the relaxed barriers by no more than they must (:meth:`_least_relaxation`).
        """
        rows = rows.compact()
        out = clip_speed(u_ref, self.max_speed)
        # Per drone, whatever the batch: a drone without a cow row gets the bounds alone here.
        u_cow, cows_ok = self.solve(u_ref, vel, rows._replace(valid=rows.valid & rows.cow))
        first = np.flatnonzero(cows_ok)
        if first.size:
            part = rows.take(first)
            out[first] = self._least_relaxation(u_ref[first], vel[first], part, ~part.cow, u_cow[first])
        rest = np.flatnonzero(~cows_ok)
        if rest.size:
            part = rows.take(rest)
            out[rest] = self._least_relaxation(u_ref[rest], vel[rest], part, part.valid, u_ref[rest])
        return out

    def _least_relaxation(
        self, u_ref: np.ndarray, vel: np.ndarray, rows: BarrierRows, relaxed: np.ndarray, start: np.ndarray
    ) -> np.ndarray:
        """The QP with the ``relaxed (P, m)`` rows loosened by the least common amount ``t`` that makes it
        feasible. ``t`` comes from one DAQP problem per drone over ``(u_x, u_y, t)``, minimise ``t^2`` (plus
        ``1e-6 |u - u_ref|^2`` to make it strictly convex) subject to ``n^T u - t <= c`` on the relaxed rows,
        the others as they are, ``t >= 0`` and the bounds as inscribed polygons (which lie inside the discs,
        so that ``t`` suffices for the exact problem too); the relaxed QP is then solved as any other.
        ``start (P, 2)``, a command within both bounds, is flown where even that fails (a drone faster than
        ``v_max``, pybullet's overshoot), slowed to the speed bound."""
        P, m = rows.offset.shape
        S = self._polygon.shape[0]
        A = np.zeros((P, m + 2 * S + 1, 3))
        b = np.zeros((P, m + 2 * S + 1))
        A[:, :m, 0] = np.where(rows.valid, rows.nx, 0.0)
        A[:, :m, 1] = np.where(rows.valid, rows.ny, 0.0)
        A[:, :m, 2] = -(rows.valid & relaxed).astype(float)
        b[:, :m] = np.where(rows.valid, rows.offset, 1.0)
        A[:, m : m + S, :2] = self._polygon
        b[:, m : m + S] = self.max_speed * self._inner
        A[:, m + S : m + 2 * S, :2] = self._polygon
        b[:, m + S : m + 2 * S] = self.reach * self._inner + vel @ self._polygon.T
        A[:, -1, 2] = -1.0  # t >= 0
        weight = _RELAX_WEIGHT
        linear = np.concatenate([-2.0 * weight * u_ref, np.zeros((P, 1))], axis=1)
        x, found = solve_batch(np.diag([2.0 * weight, 2.0 * weight, 2.0]), linear, A, b)
        t = x[:, 2] + _RELAX_SLACK
        u, ok = self.solve(u_ref, vel, rows._replace(offset=rows.offset + relaxed * t[:, None]))
        fallback = np.where(found[:, None], x[:, :2], clip_speed(start, self.max_speed))
        return np.where(ok[:, None], u, fallback)
