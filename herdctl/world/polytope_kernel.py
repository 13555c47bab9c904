"""The point of a polytope in R^3 nearest to a given point, compiled: the shield's least-relaxation solver.

:func:`herdctl.world.shield_kernel._least_relaxation` finds how little a drone's barriers must give way for
its QP to become feasible: a 3-variable QP (the command and the common relaxation), which it writes as the
projection of a point onto ``{y : rows[i] . y <= beta[i]}`` with unit rows. The reference
(:meth:`herdctl.world.shield.Shield.relax`) hands that QP to DAQP; :func:`nearest_in_polytope` solves it
by a dual active-set method of its own inside the compiled loop, so that the fallback needs no call out of
it (``tests/test_shield.py`` compares the two on random polytopes and on rush in the herd).
"""

from __future__ import annotations

import math

import numpy as np

from herdctl.jit import compiled

DEPENDENT = 1e-16  # |z|^2 below which a row lies in the span of the active ones (unit rows in R^3)
ITERATIONS = 100  # steps before the solver gives up (a few suffice: 3 variables)


@compiled
def _active_basis(rows, active, q, basis, tri):  # type: ignore[no-untyped-def]
    """An orthonormal basis ``basis[:q]`` (as rows) of the rows ``rows[active[:q]]`` by Gram-Schmidt, and
    ``tri`` upper triangular with ``rows[active[a]] = sum_b tri[b, a] basis[b]``."""
    for a in range(q):
        v0, v1, v2 = rows[active[a], 0], rows[active[a], 1], rows[active[a], 2]
        for b in range(a):
            c = basis[b, 0] * v0 + basis[b, 1] * v1 + basis[b, 2] * v2
            tri[b, a] = c
            v0, v1, v2 = v0 - c * basis[b, 0], v1 - c * basis[b, 1], v2 - c * basis[b, 2]
        length = math.sqrt(v0 * v0 + v1 * v1 + v2 * v2)
        tri[a, a] = length
        basis[a, 0], basis[a, 1], basis[a, 2] = v0 / length, v1 / length, v2 / length


@compiled
def nearest_in_polytope(rows, beta, norm, count, point, tol, y):  # type: ignore[no-untyped-def]
    """The point of ``{y : rows[i] . y <= beta[i]}`` (``rows (count, 3)`` unit) nearest to ``point (3,)``,
    by the dual active-set method of Goldfarb and Idnani (1983, "A numerically stable dual method for
    solving strictly convex quadratic programs", Math. Programming 27; DAQP, Arnström, Bemporad and
    Axehill 2022, is a dual active-set method too), the active rows' basis rebuilt at every step:
    start at ``point``, add the most broken row (``norm[i]`` times its breach, in the caller's units,
    above ``tol``) with a full step, dropping active rows whose multiplier would turn negative (partial
    steps), until none is broken; then ``y`` is computed anew as the projection of ``point`` onto the
    active rows' planes (the sum of the steps carried rounding that moved ``t`` by up to 1e-7 m/s where it
    ran to hundreds). Writes ``y (3,)``; returns False where the set is empty (or after
    :data:`ITERATIONS` steps)."""
    y[0], y[1], y[2] = point[0], point[1], point[2]
    active = np.empty(3, dtype=np.int64)
    lam = np.zeros(3)
    q = 0
    basis = np.zeros((3, 3))  # orthonormal basis of the active rows (Gram-Schmidt), as rows
    tri = np.zeros((3, 3))  # active rows = tri^T basis: tri upper triangular
    proj = np.zeros(3)
    r = np.zeros(3)
    z = np.zeros(3)
    for _ in range(ITERATIONS):
        p = -1
        worst = tol
        for i in range(count):
            breach = (rows[i, 0] * y[0] + rows[i, 1] * y[1] + rows[i, 2] * y[2] - beta[i]) * norm[i]
            if breach > worst:
                worst, p = breach, i
        if p < 0:
            # y anew, not as the sum of its steps: the projection of the point onto the active rows' planes.
            _active_basis(rows, active, q, basis, tri)
            for a in range(q):
                i = active[a]
                acc = rows[i, 0] * point[0] + rows[i, 1] * point[1] + rows[i, 2] * point[2] - beta[i]
                for b in range(a):
                    acc -= tri[b, a] * r[b]
                r[a] = acc / tri[a, a]
            y[0], y[1], y[2] = point[0], point[1], point[2]
            for a in range(q):
                y[0] -= r[a] * basis[a, 0]
                y[1] -= r[a] * basis[a, 1]
                y[2] -= r[a] * basis[a, 2]
            return True
        lam_p = 0.0
        added = False
        for _ in range(ITERATIONS):
            _active_basis(rows, active, q, basis, tri)
            # The primal direction z (row p's part outside the active rows' span, reversed) and the dual
            # one r (how fast each active multiplier falls as row p's grows).
            z[0], z[1], z[2] = -rows[p, 0], -rows[p, 1], -rows[p, 2]
            for a in range(q):
                proj[a] = basis[a, 0] * rows[p, 0] + basis[a, 1] * rows[p, 1] + basis[a, 2] * rows[p, 2]
                z[0] += proj[a] * basis[a, 0]
                z[1] += proj[a] * basis[a, 1]
                z[2] += proj[a] * basis[a, 2]
            for a in range(q - 1, -1, -1):
                acc = proj[a]
                for b in range(a + 1, q):
                    acc -= tri[a, b] * r[b]
                r[a] = acc / tri[a, a]
            partial = np.inf
            drop = -1
            for a in range(q):
                if r[a] > 0 and lam[a] / r[a] < partial:
                    partial, drop = lam[a] / r[a], a
            zz = z[0] * z[0] + z[1] * z[1] + z[2] * z[2]
            full = np.inf
            if zz > DEPENDENT:
                breach = rows[p, 0] * y[0] + rows[p, 1] * y[1] + rows[p, 2] * y[2] - beta[p]
                full = max(breach, 0.0) / zz
            step = min(partial, full)
            if step == np.inf:
                return False  # row p cannot be met with the active ones: the set is empty
            for a in range(q):
                lam[a] -= step * r[a]
            lam_p += step
            if full < np.inf:
                y[0] += step * z[0]
                y[1] += step * z[1]
                y[2] += step * z[2]
            if full <= partial:
                active[q], lam[q] = p, lam_p
                q += 1
                added = True
                break
            for a in range(drop, q - 1):  # the multiplier of active row `drop` reached 0: it leaves
                active[a], lam[a] = active[a + 1], lam[a + 1]
            q -= 1
        if not added:
            return False
    return False
