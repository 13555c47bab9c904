"""Many tiny dense QPs, one after another, with DAQP (a dual active-set solver in C).

Every problem shares one diagonal Hessian and has the form::

    minimise   0.5 x^T H x + f^T x
    subject to A x <= b

with ``x`` of a few variables and a few dozen rows. Building the arrays is the caller's (batched) work; the
solve itself is one C call per problem. DAQP was measured fastest of quadprog, daqp, osqp, clarabel and
proxsuite on these problems (``benchmarks/bench_cbf.py --solvers``) and gives exact active-set solutions.
"""

from __future__ import annotations

import daqp
import numpy as np

OPTIMAL = 1  # DAQP exit flag of an optimal solution (2, soft-optimal, cannot occur without soft rows)


def solve_batch(
    hessian: np.ndarray, linear: np.ndarray, rows: np.ndarray, upper: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Solve ``P`` QPs that share the Hessian.

    Args:
        hessian: ``(n, n)`` symmetric positive definite.
        linear: ``(P, n)`` linear cost terms ``f``.
        rows: ``(P, m, n)`` constraint matrices ``A``.
        upper: ``(P, m)`` right-hand sides ``b``.

    Returns:
        ``(x, ok)``: solutions ``(P, n)`` (zeros where not solved) and ``(P,)`` bool, True where the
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
