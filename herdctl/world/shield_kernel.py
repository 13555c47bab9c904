"""The safety shield's step, compiled: barriers and the exact per-drone QP in one loop over worlds x drones.

:meth:`herdctl.world.shield.Shield.filter` (``shield.solver=exact``) hands every flying drone of every world
to :func:`shield_step`, a loop compiled by numba (``@njit``). Per drone it does what the batched NumPy path
(:meth:`herdctl.world.shield.Shield.filter_batched`, the reference the tests compare it against) does with
arrays, with the same floating-point operations in the same order, so that both give the same bits:

1. ``u_ref``: the command clipped to the speed bound, then to ``|u - v_i| <= tau a_max``;
2. a braking-distance barrier (Wang, Ames and Egerstedt 2017;
   :func:`herdctl.world.barriers.min_distance_barrier`) per drone and per cow sensed within ``sensing_range``,
   as a half-plane ``n^T u <= c`` in the command, those that hold the whole acceleration disc left out;
3. if ``u_ref`` breaks a barrier, the projection of ``u_ref`` onto the barriers and the two bound discs
   by enumeration (:func:`herdctl.world.qp.project_planar`): the point, then its projections onto each
   constraint it breaks, then the crossings of two boundaries; the nearest feasible candidate, exact ties
   to the smallest ``x``, then ``y``;
4. if the QP is infeasible, the fallback of :meth:`herdctl.world.shield.Shield.relax` (:func:`_relax`): the
   cow barriers kept hard where they and the bounds are feasible together, the other barriers relaxed by
   their least common amount, the relaxed QP solved as in 3. The reference finds that amount with DAQP;
   the loop solves the same 3-variable QP with a dual active-set method of its own
   (:func:`herdctl.world.polytope_kernel.nearest_in_polytope`, Goldfarb and Idnani 1983), so that the
   fallback's commands agree with
   the reference's to rounding (within 1e-5 m/s, ``tests/test_shield.py``; at most 5e-11 m/s on rush in
   the herd), not bit for bit; the flags and counters agree exactly.

Why compiled: the per-drone problems are tiny (a dozen rows, a few broken) and of uneven size, which NumPy
can batch only by padding every drone to the widest one; the padded batch cost ~15 ms a step at 256 worlds
x 12 drones, the loop well under 1 ms (``benchmarks/bench_shield.py``).

The loop is compiled on first use and cached on disk (numba's ``cache=True``: next to this file, or in the
user's cache folder where that is read-only, as in an installed wheel); where no cache folder is writable it
is compiled in memory each session.
"""

from __future__ import annotations

import math

import numpy as np

from herdctl.jit import compiled
from herdctl.world.barriers import ROOT_FLOOR, TINY
from herdctl.world.polytope_kernel import nearest_in_polytope

UNCHANGED = 0  # status: the command broke no barrier and passes as sent
CHANGED = 1  # status: the command was projected onto the feasible set
INFEASIBLE = 2  # status: no command meets every barrier within the bounds (the caller's fallback flies)

_PARALLEL = 1e-12  # |det| of two unit normals below which their lines count as parallel (as qp.py)
_CLIP_FLOOR = 1e-12  # m/s, floor of a speed used as a divisor (herdctl.world.drones.clip_speed)
_DIST_FLOOR = 1e-300  # floor of a distance to a disc centre used as a divisor (as qp.py)
_PRIMAL = 1e-10  # m/s, a row of the least-relaxation QP broken by no more counts as met


@compiled
def _feasible(ux, uy, nx, ny, lv, m, cx, cy, radius, tol):  # type: ignore[no-untyped-def]
    """Whether ``(ux, uy)`` breaks none of the ``m`` half-planes nor the two discs by over ``tol``."""
    for k in range(m):
        if not nx[k] * ux + ny[k] * uy <= lv[k] + tol:
            return False
    for k in range(2):
        dx = ux - cx[k]
        dy = uy - cy[k]
        reach = radius[k] + tol
        if not dx * dx + dy * dy <= reach * reach:
            return False
    return True


@compiled
def _better(x, y, cost, bx, by, best):  # type: ignore[no-untyped-def]
    """Whether candidate ``(x, y)`` at ``cost`` beats the best so far (ties: smaller x, then y)."""
    if cost < best:
        return True
    if cost == best:
        return x < bx or (x == bx and y < by)
    return False


@compiled
def _project(px, py, nx, ny, lv, m, cx, cy, radius, tol, out):  # type: ignore[no-untyped-def]
    """The nearest point to ``(px, py)`` inside ``m`` unit half-planes ``nx u_x + ny u_y <= lv`` and two
    discs; writes it to ``out (2,)`` and returns True, or returns False (infeasible).

    Each candidate's check (feasible, then nearer than the best so far) is written out where the candidate
    is made: the same check as one helper (``@njit(inline="always")`` or not, returning the new best or
    only its cost) made :meth:`herdctl.world.shield.Shield.filter` 1.4-1.6x slower on the training env's
    random actions and 2x on rush in the herd (recorded inputs, interleaved; machine shared)."""
    if _feasible(px, py, nx, ny, lv, m, cx, cy, radius, tol):
        out[0], out[1] = px, py
        return True
    # 1 active: the projection onto each broken half-plane, and onto each disc the point is outside.
    found = False
    bx = by = 0.0
    best = np.inf
    for k in range(m):
        excess = nx[k] * px + ny[k] * py - lv[k]
        if excess > 0:
            x = px - excess * nx[k]
            y = py - excess * ny[k]
            if _feasible(x, y, nx, ny, lv, m, cx, cy, radius, tol):
                dx, dy = x - px, y - py
                cost = dx * dx + dy * dy
                if _better(x, y, cost, bx, by, best):
                    bx, by, best, found = x, y, cost, True
    for k in range(2):
        dx, dy = px - cx[k], py - cy[k]
        dist = math.sqrt(dx * dx + dy * dy)
        if dist > radius[k]:
            scale = radius[k] / max(dist, _DIST_FLOOR)
            x = cx[k] + dx * scale
            y = cy[k] + dy * scale
            if _feasible(x, y, nx, ny, lv, m, cx, cy, radius, tol):
                ex, ey = x - px, y - py
                cost = ex * ex + ey * ey
                if _better(x, y, cost, bx, by, best):
                    bx, by, best, found = x, y, cost, True
    if found:
        out[0], out[1] = bx, by
        return True
    # 2 active: crossings of two boundaries, at least one of them a constraint the point breaks.
    broken = np.empty(m, dtype=np.bool_)
    for k in range(m):
        broken[k] = nx[k] * px + ny[k] * py > lv[k]
    outside = np.empty(2, dtype=np.bool_)
    for k in range(2):
        ex, ey = px - cx[k], py - cy[k]
        outside[k] = ex * ex + ey * ey > radius[k] * radius[k]
    # Line-line: each broken row with every row after it in the order broken rows first (as qp.py sorts).
    order = np.empty(m, dtype=np.int64)
    n = 0
    for k in range(m):
        if broken[k]:
            order[n] = k
            n += 1
    first = n
    for k in range(m):
        if not broken[k]:
            order[n] = k
            n += 1
    for a in range(first):
        i = order[a]
        for b in range(a + 1, m):
            j = order[b]
            det = nx[i] * ny[j] - ny[i] * nx[j]
            if abs(det) > _PARALLEL:
                x = (lv[i] * ny[j] - lv[j] * ny[i]) / det
                y = (nx[i] * lv[j] - nx[j] * lv[i]) / det
                if _feasible(x, y, nx, ny, lv, m, cx, cy, radius, tol):
                    dx, dy = x - px, y - py
                    cost = dx * dx + dy * dy
                    if _better(x, y, cost, bx, by, best):
                        bx, by, best, found = x, y, cost, True
    # Line-disc.
    for k in range(2):
        r = radius[k]
        for a in range(m):
            if not (broken[a] or outside[k]):
                continue
            off = lv[a] - (nx[a] * cx[k] + ny[a] * cy[k])
            fx, fy = cx[k] + off * nx[a], cy[k] + off * ny[a]
            half = r * r - off * off
            if not half >= 0:
                continue
            chord = math.sqrt(max(half, 0.0))
            tx, ty = -ny[a] * chord, nx[a] * chord
            for x, y in ((fx + tx, fy + ty), (fx - tx, fy - ty)):
                if _feasible(x, y, nx, ny, lv, m, cx, cy, radius, tol):
                    dx, dy = x - px, y - py
                    cost = dx * dx + dy * dy
                    if _better(x, y, cost, bx, by, best):
                        bx, by, best, found = x, y, cost, True
    # Disc-disc.
    gx, gy = cx[1] - cx[0], cy[1] - cy[0]
    r1, r2 = radius[0], radius[1]
    d = math.sqrt(gx * gx + gy * gy)
    if d > 0 and d <= r1 + r2 and d >= abs(r1 - r2) and (outside[0] or outside[1]):
        along = (r1 * r1 - r2 * r2 + d * d) / (2.0 * d)
        height = math.sqrt(max(r1 * r1 - along * along, 0.0))
        ax, ay = gx / d, gy / d
        ox, oy = cx[0] + along * ax, cy[0] + along * ay
        for x, y in ((ox - height * ay, oy + height * ax), (ox + height * ay, oy - height * ax)):
            if _feasible(x, y, nx, ny, lv, m, cx, cy, radius, tol):
                dx, dy = x - px, y - py
                cost = dx * dx + dy * dy
                if _better(x, y, cost, bx, by, best):
                    bx, by, best, found = x, y, cost, True
    if found:
        out[0], out[1] = bx, by
    return found


@compiled
def _row(dx, dy, wx, wy, vx, vy, distance, accel, scale, decay):  # type: ignore[no-untyped-def]
    """``(nx, ny, offset)`` of one barrier (``Shield._rows``): ``x_i - x_j = (dx, dy)``, ``v_i - v_j =
    (wx, wy)``, the drone's velocity ``(vx, vy)``, ``distance`` with the margin, ``scale = tau share``."""
    r = math.sqrt(dx * dx + dy * dy)
    if r > TINY:
        inv = 1.0 / r
        ux, uy = dx * inv, dy * inv
    else:  # two at one point (a collision already): any direction, the row still a unit
        ux, uy = 1.0, 0.0
    closing = ux * wx + uy * wy
    speed_sq = wx * wx + wy * wy
    root = math.sqrt(2.0 * accel * max(r - distance, ROOT_FLOOR))
    h = root + closing
    lie_f = (speed_sq - closing * closing) / max(r, TINY) + accel * closing / root
    slack = scale * (lie_f + decay * h)
    return -ux, -uy, slack - (ux * vx + uy * vy)


@compiled
def _unit_rows(nx, ny, offset, use, shift, m, unit_x, unit_y, level):  # type: ignore[no-untyped-def]
    """The rows ``k < m`` with ``use[k]`` as unit half-planes (``project_planar`` normalises them), each
    offset moved out by ``shift[k]`` first; written to ``unit_x, unit_y, level``; returns their count."""
    q = 0
    for k in range(m):
        if not use[k]:
            continue
        length = math.sqrt(nx[k] * nx[k] + ny[k] * ny[k])
        if length > 0:
            inv = 1.0 / length
            unit_x[q], unit_y[q], level[q] = nx[k] * inv, ny[k] * inv, (offset[k] + shift[k]) * inv
            q += 1
    return q


@compiled
def _least_relaxation(  # type: ignore[no-untyped-def]
    rx,
    ry,
    vx,
    vy,
    nx,
    ny,
    offset,
    relaxed,
    m,
    polygon,
    inner,
    max_speed,
    reach,
    weight,
    tol,
    rows,
    beta,
    norm,
    x,
):
    """The least common relaxation ``t`` of the ``relaxed`` rows as :meth:`Shield._least_relaxation` poses
    it to DAQP: over ``x = (u_x, u_y, t)``, minimise ``t^2 + weight |u - u_ref|^2`` subject to
    ``n^T u - t <= c`` on the relaxed rows, ``n^T u <= c`` on the others, the speed and acceleration
    bounds as the inscribed polygons ``polygon (S, 2)`` (``inner`` the polygon's inner radius over its
    radius) and ``t >= 0``. In the coordinates ``y = H^(1/2) x`` (``H = diag(2 w, 2 w, 2)``) that is the
    projection of ``H^(1/2) (u_ref, 0)`` onto a polytope
    (:func:`~herdctl.world.polytope_kernel.nearest_in_polytope`). Writes ``x (3,)``
    (zeros where infeasible, as :func:`herdctl.world.qp.solve_batch`); returns whether it was solved.
    ``rows (>= m + 2 S + 1, 3)``, ``beta``, ``norm``: work space."""
    su = math.sqrt(2.0 * weight)
    st = math.sqrt(2.0)
    sides = polygon.shape[0]
    count = 0
    for k in range(m + 2 * sides + 1):
        if k < m:
            gx, gy, gt, h = nx[k], ny[k], -1.0 if relaxed[k] else 0.0, offset[k]
        elif k < m + 2 * sides:
            s = (k - m) % sides
            gx, gy, gt = polygon[s, 0], polygon[s, 1], 0.0
            if k < m + sides:
                h = max_speed * inner
            else:
                h = reach * inner + (vx * gx + vy * gy)
        else:
            gx, gy, gt, h = 0.0, 0.0, -1.0, 0.0  # t >= 0
        ax, ay, at = gx / su, gy / su, gt / st
        length = math.sqrt(ax * ax + ay * ay + at * at)
        if not length > 0:
            continue
        rows[count, 0], rows[count, 1], rows[count, 2] = ax / length, ay / length, at / length
        beta[count] = h / length
        norm[count] = length
        count += 1
    point = np.empty(3)
    point[0], point[1], point[2] = su * rx, su * ry, 0.0
    y = np.empty(3)
    if nearest_in_polytope(rows, beta, norm, count, point, tol, y):
        x[0], x[1], x[2] = y[0] / su, y[1] / su, y[2] / st
        return True
    x[0] = x[1] = x[2] = 0.0
    return False


@compiled
def _relax(  # type: ignore[no-untyped-def]
    rx,
    ry,
    vx,
    vy,
    nx,
    ny,
    offset,
    cow,
    m,
    cx,
    cy,
    radius,
    tolerance,
    polygon,
    inner,
    weight,
    slack,
    work,
    out,
):
    """The fallback of an infeasible drone (:meth:`herdctl.world.shield.Shield.relax`, per drone): the
    cow rows hard and the drone rows relaxed by their least common amount if the cow rows alone are
    feasible, else every row relaxed; the relaxed QP solved exactly; DAQP's least relaxation replaced by
    :func:`_least_relaxation`. ``(rx, ry)`` is ``u_ref``, ``(vx, vy)`` the drone's velocity, the rows
    ``k < m`` its barriers (``cow[k]``: a drone-cow row), ``cx, cy, radius`` the bound discs (centre 1
    at the velocity), ``polygon, inner, weight`` the least-relaxation QP's (:func:`_least_relaxation`),
    ``slack`` (m/s) added to its relaxation, ``work`` the buffers. Writes the command to ``out (2,)``."""
    unit_x, unit_y, level, relaxed, shift, rows, beta, norm, x, start = work
    max_speed, reach = radius[0], radius[1]
    # The cow rows alone (with no cow row: the bounds alone).
    for k in range(m):
        shift[k] = 0.0
    q = _unit_rows(nx, ny, offset, cow, shift, m, unit_x, unit_y, level)
    cows_ok = _project(rx, ry, unit_x, unit_y, level, q, cx, cy, radius, tolerance, start)
    for k in range(m):
        relaxed[k] = not cow[k] if cows_ok else True
    if not cows_ok:
        start[0], start[1] = rx, ry
    found = _least_relaxation(
        rx, ry, vx, vy, nx, ny, offset, relaxed, m, polygon, inner, max_speed, reach, weight, _PRIMAL,
        rows, beta, norm, x,
    )  # fmt: skip
    t = x[2] + slack
    for k in range(m):
        shift[k] = relaxed[k] * t
        relaxed[k] = True  # now: every row takes part in the relaxed QP
    q = _unit_rows(nx, ny, offset, relaxed, shift, m, unit_x, unit_y, level)
    if _project(rx, ry, unit_x, unit_y, level, q, cx, cy, radius, tolerance, out):
        return
    if found:
        out[0], out[1] = x[0], x[1]
        return
    speed = math.sqrt(start[0] * start[0] + start[1] * start[1])
    f = min(1.0, max_speed / max(speed, _CLIP_FLOOR))
    out[0], out[1] = start[0] * f, start[1] * f


@compiled
def shield_step(  # type: ignore[no-untyped-def]
    command,
    position,
    velocity,
    mask,
    cattle,
    drones,
    cows,
    max_speed,
    reach,
    sensing_range,
    drone_distance,
    drone_accel,
    drone_scale,
    cow_distance,
    cow_accel,
    cow_scale,
    cow_speed,
    decay,
    tolerance,
    polygon,
    inner,
    relax_weight,
    relax_slack,
):
    """The shield's step over every drone of every world, the infeasible drones' fallback included.

    :param command: ``(W, D, 2)`` float64 velocity commands, m/s, zero in the slots that do not fly.
    :param position, velocity: ``(W, D, 2)`` float64 drone state, m and m/s.
    :param mask: ``(W, D)`` bool, the drones that fly.
    :param cattle: ``(W, n, 2)`` float64 cow positions, m.
    :param drones, cows: whether drone-drone and drone-cow barriers are on.
    :param max_speed: ``v_max``, m/s; reach: ``tau a_max``, m/s.
    :param sensing_range: m. drone_distance, cow_distance: the distances kept plus the margin, m.
    :param drone_accel, cow_accel: the braking acceleration ``A`` budgeted per pair, m/s^2.
    :param drone_scale, cow_scale: ``tau share``, s. cow_speed: m/s. decay: ``alpha``, 1/s.
    :param tolerance: m/s, a command that breaks no barrier by more passes unchanged.
    :param polygon: ``(S, 2)`` the unit vertices of the inscribed polygon of the least-relaxation QP;
        inner: its inner radius over its radius. relax_weight: the weight of ``|u - u_ref|^2`` in that
        QP; relax_slack: m/s, added to its relaxation (:func:`_relax`).

    :return: ``(out, status, change)``: ``(W, D, 2)`` the filtered commands (as sent where unchanged; the
        fallback's where infeasible), ``(W, D)`` int8 :data:`UNCHANGED` / :data:`CHANGED` /
        :data:`INFEASIBLE`, and ``(W, D)`` ``|out - u_ref|``.
    """
    W, D = mask.shape
    n_cows = cattle.shape[1]
    out = command.copy()
    status = np.zeros((W, D), dtype=np.int8)
    change = np.zeros((W, D))
    size = D + n_cows
    nx, ny, offset = np.empty(size), np.empty(size), np.empty(size)
    cow = np.zeros(size, dtype=np.bool_)
    unit_x, unit_y, level = np.empty(size), np.empty(size), np.empty(size)
    everything, no_shift = np.ones(size, dtype=np.bool_), np.zeros(size)
    wide = size + 2 * polygon.shape[0] + 1
    work = (
        unit_x, unit_y, level, np.empty(size, dtype=np.bool_), np.empty(size),
        np.empty((wide, 3)), np.empty(wide), np.empty(wide), np.empty(3), np.empty(2),
    )  # fmt: skip
    cx, cy, radius = np.zeros(2), np.zeros(2), np.empty(2)
    radius[0], radius[1] = max_speed, reach
    solution = np.empty(2)
    reach_sq = sensing_range * sensing_range
    for w in range(W):
        for d in range(D):
            if not mask[w, d]:
                continue
            px, py = position[w, d, 0], position[w, d, 1]
            vx, vy = velocity[w, d, 0], velocity[w, d, 1]
            # u_ref (Shield.reference): clip_speed(command, v_max), then v + clip_speed(target - v, reach).
            c0, c1 = command[w, d, 0], command[w, d, 1]
            speed = math.sqrt(c0 * c0 + c1 * c1)
            f = min(1.0, max_speed / max(speed, _CLIP_FLOOR))
            ex, ey = c0 * f - vx, c1 * f - vy
            speed = math.sqrt(ex * ex + ey * ey)
            g = min(1.0, reach / max(speed, _CLIP_FLOOR))
            rx, ry = vx + ex * g, vy + ey * g
            # The barriers, drones first then cows (Shield.barrier_rows with prune).
            m = 0
            if drones:
                for j in range(D):
                    if j == d or not mask[w, j]:
                        continue
                    dx, dy = px - position[w, j, 0], py - position[w, j, 1]
                    if not dx * dx + dy * dy < reach_sq:
                        continue
                    wx, wy = vx - velocity[w, j, 0], vy - velocity[w, j, 1]
                    a, b, c = _row(dx, dy, wx, wy, vx, vy, drone_distance, drone_accel, drone_scale, decay)
                    if a * vx + b * vy + reach > c:
                        nx[m], ny[m], offset[m], cow[m] = a, b, c, False
                        m += 1
            if cows:
                for j in range(n_cows):
                    dx, dy = px - cattle[w, j, 0], py - cattle[w, j, 1]
                    if not dx * dx + dy * dy < reach_sq:
                        continue
                    # The cow is taken to run straight at the drone at cow_speed.
                    s = cow_speed / max(math.sqrt(dx * dx + dy * dy), TINY)
                    wx, wy = vx - dx * s, vy - dy * s
                    a, b, c = _row(dx, dy, wx, wy, vx, vy, cow_distance, cow_accel, cow_scale, decay)
                    if a * vx + b * vy + reach > c:
                        nx[m], ny[m], offset[m], cow[m] = a, b, c, True
                        m += 1
            worst = -np.inf
            for k in range(m):
                worst = max(worst, nx[k] * rx + ny[k] * ry - offset[k])
            if not worst > tolerance:
                continue
            # The QP on unit rows (project_planar normalises them).
            q = _unit_rows(nx, ny, offset, everything, no_shift, m, unit_x, unit_y, level)
            cx[1], cy[1] = vx, vy
            if _project(rx, ry, unit_x, unit_y, level, q, cx, cy, radius, tolerance, solution):
                status[w, d] = CHANGED
            else:
                status[w, d] = INFEASIBLE
                _relax(rx, ry, vx, vy, nx, ny, offset, cow, m, cx, cy, radius, tolerance, polygon, inner,
                       relax_weight, relax_slack, work, solution)  # fmt: skip
            out[w, d, 0], out[w, d, 1] = solution[0], solution[1]
            mx, my = solution[0] - rx, solution[1] - ry
            change[w, d] = math.sqrt(mx * mx + my * my)
    return out, status, change
