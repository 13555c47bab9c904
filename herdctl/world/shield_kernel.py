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
   to the smallest ``x``, then ``y``.

Why compiled: the per-drone problems are tiny (a dozen rows, a few broken) and of uneven size, which NumPy
can batch only by padding every drone to the widest one; the padded batch cost ~15 ms a step at 256 worlds
x 12 drones, the loop well under 1 ms (``benchmarks/bench_shield.py``). A drone whose QP is infeasible
comes back flagged; :meth:`herdctl.world.shield.Shield.relax` (NumPy and DAQP, rare) gives its fallback.

The loop is compiled on first use and cached on disk (numba's ``cache=True``: next to this file, or in the
user's cache folder where that is read-only, as in an installed wheel); where no cache folder is writable it
is compiled in memory each session.
"""

from __future__ import annotations

import math
import warnings

import numpy as np
from numba import njit

from herdctl.world.barriers import ROOT_FLOOR, TINY

UNCHANGED = 0  # status: the command broke no barrier and passes as sent
CHANGED = 1  # status: the command was projected onto the feasible set
INFEASIBLE = 2  # status: no command meets every barrier within the bounds (the caller's fallback flies)

_PARALLEL = 1e-12  # |det| of two unit normals below which their lines count as parallel (as qp.py)
_CLIP_FLOOR = 1e-12  # m/s, floor of a speed used as a divisor (herdctl.world.drones.clip_speed)
_DIST_FLOOR = 1e-300  # floor of a distance to a disc centre used as a divisor (as qp.py)


_uncached: list[str] = []  # the functions numba found no writable cache folder for


def _jit(function):  # type: ignore[no-untyped-def]
    """``njit`` cached on disk where a cache folder is writable, else in memory (numba raises at decoration
    when it finds no writable cache location); the first such function warns, once."""
    options = {"nogil": True, "error_model": "numpy"}  # numpy: x / 0 is inf or nan, as in NumPy
    try:
        return njit(cache=True, **options)(function)
    except RuntimeError as error:  # "cannot cache function ...: no locator available for file ..."
        if not _uncached:
            warnings.warn(
                f"herdctl: no writable cache folder for numba ({error}); the shield's loop is compiled in "
                "memory, once per process (set NUMBA_CACHE_DIR to a writable folder to keep it)",
                stacklevel=2,
            )
        _uncached.append(function.__name__)
        return njit(cache=False, **options)(function)


@_jit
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


@_jit
def _better(x, y, cost, bx, by, best):  # type: ignore[no-untyped-def]
    """Whether candidate ``(x, y)`` at ``cost`` beats the best so far (ties: smaller x, then y)."""
    if cost < best:
        return True
    if cost == best:
        return x < bx or (x == bx and y < by)
    return False


@_jit
def _project(px, py, nx, ny, lv, m, cx, cy, radius, tol, out):  # type: ignore[no-untyped-def]
    """The nearest point to ``(px, py)`` inside ``m`` unit half-planes ``nx u_x + ny u_y <= lv`` and two
    discs; writes it to ``out (2,)`` and returns True, or returns False (infeasible)."""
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


@_jit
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


@_jit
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
):
    """The shield's step over every drone of every world.

    Args:
        command: ``(W, D, 2)`` float64 velocity commands, m/s, zero in the slots that do not fly.
        position, velocity: ``(W, D, 2)`` float64 drone state, m and m/s.
        mask: ``(W, D)`` bool, the drones that fly.
        cattle: ``(W, n, 2)`` float64 cow positions, m.
        drones, cows: whether drone-drone and drone-cow barriers are on.
        max_speed: ``v_max``, m/s; reach: ``tau a_max``, m/s.
        sensing_range: m. drone_distance, cow_distance: the distances kept plus the margin, m.
        drone_accel, cow_accel: the braking acceleration ``A`` budgeted per pair, m/s^2.
        drone_scale, cow_scale: ``tau share``, s. cow_speed: m/s. decay: ``alpha``, 1/s.
        tolerance: m/s, a command that breaks no barrier by more passes unchanged.

    Returns:
        ``(out, u_ref, status, change)``: ``(W, D, 2)`` the filtered commands (as sent where unchanged;
        ``u_ref`` where infeasible: the caller's fallback replaces them), ``(W, D, 2)`` the references,
        ``(W, D)`` int8 :data:`UNCHANGED` / :data:`CHANGED` / :data:`INFEASIBLE`, and ``(W, D)``
        ``|out - u_ref|``.
    """
    W, D = mask.shape
    n_cows = cattle.shape[1]
    out = command.copy()
    u_ref = np.zeros((W, D, 2))
    status = np.zeros((W, D), dtype=np.int8)
    change = np.zeros((W, D))
    size = D + n_cows
    nx, ny, offset = np.empty(size), np.empty(size), np.empty(size)
    unit_x, unit_y, level = np.empty(size), np.empty(size), np.empty(size)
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
            u_ref[w, d, 0], u_ref[w, d, 1] = rx, ry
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
                        nx[m], ny[m], offset[m] = a, b, c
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
                        nx[m], ny[m], offset[m] = a, b, c
                        m += 1
            worst = -np.inf
            for k in range(m):
                worst = max(worst, nx[k] * rx + ny[k] * ry - offset[k])
            if not worst > tolerance:
                continue
            # The QP on unit rows (project_planar normalises them).
            q = 0
            for k in range(m):
                length = math.sqrt(nx[k] * nx[k] + ny[k] * ny[k])
                if length > 0:
                    inv = 1.0 / length
                    unit_x[q], unit_y[q], level[q] = nx[k] * inv, ny[k] * inv, offset[k] * inv
                    q += 1
            cx[1], cy[1] = vx, vy
            if _project(rx, ry, unit_x, unit_y, level, q, cx, cy, radius, tolerance, solution):
                status[w, d] = CHANGED
                out[w, d, 0], out[w, d, 1] = solution[0], solution[1]
                mx, my = solution[0] - rx, solution[1] - ry
                change[w, d] = math.sqrt(mx * mx + my * my)
            else:
                status[w, d] = INFEASIBLE
                out[w, d, 0], out[w, d, 1] = rx, ry
    return out, u_ref, status, change
