"""Many tiny QPs: DAQP one problem at a time, and an exact batched projection in the plane.

:func:`solve_batch` solves dense QPs that share one Hessian,

    minimise   0.5 x^T H x + f^T x
    subject to A x <= b,

with DAQP (a dual active-set solver in C), one C call per problem; the CBF herder's 4-variable QPs
(:mod:`herdctl.control.cbf`) use it. DAQP was measured fastest of quadprog, daqp, osqp, clarabel and
proxsuite on those problems (``benchmarks/bench_cbf.py --solvers``) and gives exact active-set solutions.

:func:`project_planar` solves the safety shield's problems (:mod:`herdctl.world.shield`), the Euclidean
projection of a point of the plane onto an intersection of half-planes and discs,

    minimise   |u - p|^2
    subject to n_k^T u <= c_k  (half-planes),   |u - o_l| <= R_l  (discs),

for every problem of a batch at once, by enumeration. The feasible set is convex, so the projection is
unique, and it lies either at ``p`` (no constraint active), at the projection of ``p`` onto one constraint's
boundary (one active), or where two boundaries meet (two or more active), and at least one of its active
constraints is one that ``p`` breaks (else the projection onto them alone, which it also is, would be ``p``).
Every such candidate is computed for every problem with array operations, those outside the feasible set
(within a tolerance) are dropped, and the nearest one left is the solution (exact ties to the smallest
coordinates, so the order of candidates, which a batch's padding changes, never matters, and which
candidates a problem may use is decided per problem: its answer does not depend on its batch); none left
means the problem is infeasible. Exact up to rounding, with no iterations, and the discs exact rather than
polygons.
"""

from __future__ import annotations

import daqp
import numpy as np

OPTIMAL = 1  # DAQP exit flag of an optimal solution (2, soft-optimal, cannot occur without soft rows)
_PARALLEL = 1e-12  # |det| of two unit normals below which their lines count as parallel


def solve_batch(
    hessian: np.ndarray, linear: np.ndarray, rows: np.ndarray, upper: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Solve ``P`` QPs that share the Hessian, with DAQP.

    :param hessian: ``(n, n)`` symmetric positive definite.
    :param linear: ``(P, n)`` linear cost terms ``f``.
    :param rows: ``(P, m, n)`` constraint matrices ``A``.
    :param upper: ``(P, m)`` right-hand sides ``b``.

    :return: ``(x, ok)``: solutions ``(P, n)`` (zeros where not solved) and ``(P,)`` bool, True where the
        problem was solved to optimality (False: infeasible, or the solver gave up).
    """
    count, m, n = rows.shape
    x = np.zeros((count, n))
    ok = np.zeros(count, dtype=bool)
    if count == 0:
        return x, ok
    H = np.ascontiguousarray(hessian, dtype=np.float64)
    lower = np.full(m, -1e30)
    sense = np.zeros(m, dtype=np.intc)
    linear = np.ascontiguousarray(linear, dtype=np.float64)
    rows = np.ascontiguousarray(rows, dtype=np.float64)
    upper = np.ascontiguousarray(upper, dtype=np.float64)
    for k in range(count):
        sol, _, flag, _ = daqp.solve(H, linear[k], rows[k], upper[k], lower, sense)
        if flag == OPTIMAL:
            x[k] = sol
            ok[k] = True
    return x, ok


def project_planar(
    point: np.ndarray,
    normals: np.ndarray,
    offsets: np.ndarray,
    valid: np.ndarray,
    centres: np.ndarray,
    radii: np.ndarray,
    tolerance: float = 1e-9,
) -> tuple[np.ndarray, np.ndarray]:
    """The nearest point to ``point`` inside half-planes and discs, for ``P`` problems at once.

    Candidates are tried by the number of active constraints: the point itself; then its projection onto
    each constraint it breaks (one of these that meets every constraint is the solution, as the feasible
    set lies inside that constraint's set); then, for the problems still open, every crossing of two
    constraint boundaries (the nearest feasible one is the solution).

    :param point: ``(P, 2)`` the points to project.
    :param normals: ``(P, m, 2)`` half-plane normals ``n_k`` (any non-zero length where valid).
    :param offsets: ``(P, m)`` right-hand sides ``c_k`` of ``n_k^T u <= c_k``.
    :param valid: ``(P, m)`` bool, the rows that count (the others are ignored).
    :param centres: ``(P, q, 2)`` disc centres ``o_l``.
    :param radii: ``(P, q)`` disc radii ``R_l`` (> 0).
    :param tolerance: a candidate counts as feasible when it breaks no constraint by more than this (in the
        units of ``u``, the rows taken with unit normals).

    :return: ``(u, feasible)``: ``(P, 2)`` the projections (``point`` where infeasible) and ``(P,)`` bool.
    """
    point = np.asarray(point, dtype=float)
    nx, ny = normals[..., 0], normals[..., 1]
    length = np.sqrt(nx * nx + ny * ny)
    valid = valid & (length > 0)
    inv = np.where(valid, 1.0 / np.where(valid, length, 1.0), 0.0)
    problem = _Planar(
        point[:, 0].copy(),
        point[:, 1].copy(),
        nx * inv,
        ny * inv,
        np.where(valid, np.where(valid, offsets, 0.0) * inv, np.inf),  # invalid rows: 0 <= inf
        valid,
        np.ascontiguousarray(centres[..., 0]),
        np.ascontiguousarray(centres[..., 1]),
        np.asarray(radii, dtype=float),
        tolerance,
    )
    u = point.copy()
    feasible = np.zeros(point.shape[0], dtype=bool)
    if point.shape[0] == 0:
        return u, feasible
    # 0 active: the point itself.
    inside = problem.feasible(problem.px[:, None], problem.py[:, None])[:, 0]
    feasible |= inside
    open_ = np.flatnonzero(~inside)
    # 1 active (the projection onto one broken constraint), then 2 (where two boundaries cross): each stage
    # settles the problems it finds a feasible candidate for and hands the rest on.
    for candidates in (_Planar.single, _Planar.pairs):
        if open_.size == 0:
            break
        sub = problem.take(open_)
        x, y, found = _nearest(sub, *candidates(sub))
        u[open_[found], 0], u[open_[found], 1] = x[found], y[found]
        feasible[open_[found]] = True
        open_ = open_[~found]
    return u, feasible


class _Planar:
    """One batch of planar projection problems, in components: the point ``(px, py)`` ``(P,)``, unit
    half-plane normals ``(nx, ny)`` and levels ``lv`` ``(P, m)`` (``n^T u <= lv``), disc centres ``(cx, cy)``
    and radii ``r`` ``(P, q)``."""

    def __init__(self, px, py, nx, ny, lv, valid, cx, cy, r, tol) -> None:  # type: ignore[no-untyped-def]
        self.px, self.py, self.nx, self.ny, self.lv, self.valid = px, py, nx, ny, lv, valid
        self.cx, self.cy, self.r, self.tol = cx, cy, r, tol

    def take(self, idx: np.ndarray) -> _Planar:
        fields = (self.px, self.py, self.nx, self.ny, self.lv, self.valid, self.cx, self.cy, self.r)
        return _Planar(*(a[idx] for a in fields), self.tol)

    def feasible(self, ux: np.ndarray, uy: np.ndarray) -> np.ndarray:
        """``(P, N)`` bool: the candidates ``(ux, uy)`` ``(P, N)`` break no constraint by over ``tol``."""
        ok = np.ones(ux.shape, dtype=bool)
        for k in range(self.lv.shape[1]):
            nx, ny, lv = self.nx[:, k : k + 1], self.ny[:, k : k + 1], self.lv[:, k : k + 1]
            ok &= nx * ux + ny * uy <= lv + self.tol
        for k in range(self.r.shape[1]):
            dx, dy = ux - self.cx[:, k : k + 1], uy - self.cy[:, k : k + 1]
            reach = self.r[:, k : k + 1] + self.tol
            ok &= dx * dx + dy * dy <= reach * reach
        return ok

    def single(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The projections onto each broken constraint alone: ``(ux, uy, usable)`` ``(P, b + q)``, ``b`` the
        most half-planes any point breaks (each problem's broken ones first: a point breaks few of them)."""
        nx, ny = self.nx, self.ny
        excess = np.where(self.valid, nx * self.px[:, None] + ny * self.py[:, None] - self.lv, 0.0)
        broken = self.valid & (excess > 0)
        width = int(broken.sum(1).max(initial=0))
        if width < broken.shape[1]:
            order = np.argsort(~broken, axis=1, kind="stable")[:, :width]
            nx, ny, excess, broken = (np.take_along_axis(a, order, axis=1) for a in (nx, ny, excess, broken))
        lx = self.px[:, None] - excess * nx
        ly = self.py[:, None] - excess * ny
        dx, dy = self.px[:, None] - self.cx, self.py[:, None] - self.cy
        dist = np.sqrt(dx * dx + dy * dy)
        scale = self.r / np.maximum(dist, 1e-300)
        outside = dist > self.r
        return (
            np.concatenate([lx, self.cx + dx * scale], axis=1),
            np.concatenate([ly, self.cy + dy * scale], axis=1),
            np.concatenate([broken, outside], axis=1),
        )

    def pairs(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Every crossing of two boundaries that can hold the solution: line-line, line-circle and
        circle-circle crossings, of pairs with at least one constraint the point breaks. ``(ux, uy, usable)``.

        Only those can: the solution ``u`` is also the projection onto the intersection of its active
        constraints alone (a convex set holding the feasible one), so were ``p`` inside all of them, ``u``
        would be ``p`` itself. Each problem's broken rows are put first, and a batch in which no point
        breaks a disc has its line-disc crossings computed only for as many rows as the most any problem
        breaks."""
        xs: list[np.ndarray] = []
        ys: list[np.ndarray] = []
        oks: list[np.ndarray] = []
        P, m = self.lv.shape
        q = self.r.shape[1]
        ex, ey = self.px[:, None] - self.cx, self.py[:, None] - self.cy
        outside = ex * ex + ey * ey > self.r * self.r  # (P, q): the point breaks the disc
        broken = self.valid & (self.nx * self.px[:, None] + self.ny * self.py[:, None] > self.lv)
        order = np.argsort(~broken, axis=1, kind="stable")  # each problem's broken rows first
        nx, ny, lv, valid, broken = (
            np.take_along_axis(a, order, axis=1) for a in (self.nx, self.ny, self.lv, self.valid, broken)
        )
        first = max(int(broken.sum(1).max(initial=0)), 1)
        if m >= 2:
            i, j = (a.ravel() for a in np.meshgrid(np.arange(first), np.arange(m), indexing="ij"))
            i, j = i[i < j], j[i < j]
            ax, ay, bx, by = nx[:, i], ny[:, i], nx[:, j], ny[:, j]
            det = ax * by - ay * bx
            ok = broken[:, i] & valid[:, j] & (np.abs(det) > _PARALLEL)
            safe = np.where(ok, det, 1.0)
            ci, cj = np.where(ok, lv[:, i], 0.0), np.where(ok, lv[:, j], 0.0)
            xs.append((ci * by - cj * ay) / safe)
            ys.append((ax * cj - bx * ci) / safe)
            oks.append(ok)
        for k in range(q):
            cut = m if outside[:, k].any() else first
            lx, ly, ll, lvalid, lbroken = (a[:, :cut] for a in (nx, ny, lv, valid, broken))
            cx, cy, r = self.cx[:, k : k + 1], self.cy[:, k : k + 1], self.r[:, k : k + 1]
            off = np.where(lvalid, ll, 0.0) - (lx * cx + ly * cy)
            fx, fy = cx + off * lx, cy + off * ly  # the foot of the perpendicular from the centre
            half = r * r - off * off
            ok = lvalid & (half >= 0) & (lbroken | outside[:, k : k + 1])
            chord = np.sqrt(np.maximum(half, 0.0))
            tx, ty = -ly * chord, lx * chord
            xs += [fx + tx, fx - tx]
            ys += [fy + ty, fy - ty]
            oks += [ok, ok]
        for k, o in zip(*np.triu_indices(q, 1), strict=True):
            gx, gy = self.cx[:, o] - self.cx[:, k], self.cy[:, o] - self.cy[:, k]
            r1, r2 = self.r[:, k], self.r[:, o]
            d = np.sqrt(gx * gx + gy * gy)
            ok = (d > 0) & (d <= r1 + r2) & (d >= np.abs(r1 - r2)) & (outside[:, k] | outside[:, o])
            d_safe = np.where(ok, d, 1.0)
            along = (r1 * r1 - r2 * r2 + d_safe * d_safe) / (2.0 * d_safe)
            height = np.sqrt(np.maximum(r1 * r1 - along * along, 0.0))
            ax, ay = gx / d_safe, gy / d_safe
            bx, by = self.cx[:, k] + along * ax, self.cy[:, k] + along * ay
            xs += [(bx - height * ay)[:, None], (bx + height * ay)[:, None]]
            ys += [(by + height * ax)[:, None], (by - height * ax)[:, None]]
            oks += [ok[:, None], ok[:, None]]
        if not xs:
            empty = np.zeros((P, 0))
            return empty, empty, np.zeros((P, 0), dtype=bool)
        return np.concatenate(xs, axis=1), np.concatenate(ys, axis=1), np.concatenate(oks, axis=1)


def _nearest(
    problem: _Planar, ux: np.ndarray, uy: np.ndarray, usable: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Of the candidates ``(P, N)``, each problem's feasible one nearest its point: ``(x, y, found)``."""
    if ux.shape[1] == 0:
        return problem.px.copy(), problem.py.copy(), np.zeros(ux.shape[0], dtype=bool)
    fine = usable & problem.feasible(ux, uy)
    dx, dy = ux - problem.px[:, None], uy - problem.py[:, None]
    cost = np.where(fine, dx * dx + dy * dy, np.inf)
    # Exact ties go to the smallest x, then y: the answer never depends on the candidates' order.
    tied = cost == cost.min(-1, keepdims=True)
    low_x = np.where(tied, ux, np.inf)
    tied &= low_x == low_x.min(-1, keepdims=True)
    best = np.where(tied, uy, np.inf).argmin(-1)[:, None]
    x = np.take_along_axis(ux, best, axis=1)[:, 0]
    y = np.take_along_axis(uy, best, axis=1)[:, 0]
    return x, y, fine.any(-1)
