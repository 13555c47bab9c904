"""The reward's per-drone terms, compiled (issue 16): what
:meth:`herdctl.env.reward_model.RewardModel.compute_numpy` does in some hundred small NumPy calls on
``(W, D)`` arrays, in two loops around one ``np.exp``.

At farm scale (one world of 24 drones) the reward's cost was the calls, not the arithmetic. The loops keep the
bits of the NumPy code (:meth:`RewardModel.compute_numpy`, the reference the tests hold them to), as
:mod:`herdctl.world.step_kernel`'s do:

- only ``+ - * /``, ``sqrt``, comparisons and the same order of operations as the NumPy expressions;
- ``exp`` stays in NumPy (its SIMD version's last bit differs from the C library's for a few per cent of
  arguments): :func:`exponents` writes every argument into one flat array, the caller takes ``np.exp`` of it
  once, and :func:`terms` reads the results from the same places; ``sin`` comes from a table the caller
  filled with NumPy (:func:`sin_table`);
- sums over an axis follow NumPy's order: :func:`_row_sum` is its pairwise summation of a contiguous row
  (sequential below 8 values, eight interleaved partial sums up to 128, halves beyond).

Flat exponent layout, per world ``w`` (``kd``, ``kc``, ``ks`` the drone-drone, drone-cattle and ring-spacing
neighbour counts): the drone-drone attraction ``(D, kd)``, the drone-cattle near and far exponentials
``(D, kc, 3)``, the ring ``(D,)`` and ring-spacing ``(D, ks)`` exponentials (when the ring terms are on), then
one centring exponential per world after every world's block.
"""

from __future__ import annotations

import numpy as np

from herdctl.jit import compiled

# Indices into the constants array (RewardModel._constants), one float each.
C_DD_D_STAR, C_DD_SIGMA, C_DD_P_COLL, C_DD_R_COLL, C_DD_R_L, C_DD_LONG_SCALE = 0, 1, 2, 3, 4, 5
C_DD_LONG_GAIN, C_DD_BONUS, C_DD_PEAK = 6, 7, 8
C_DC_A, C_DC_B, C_DC_D, C_DC_NEAR_DIV, C_DC_CLOSE_DIV, C_DC_NEG_LAM, C_DC_R0, C_DC_CONT, C_DC_PEAK = (
    9,
    10,
    11,
    12,
    13,
    14,
    15,
    16,
    17,
)
C_CENTROID_GAIN, C_CENTROID_MAX, C_CENTRING_SCALE = 18, 19, 20
C_RING_STANDOFF, C_RING_SCALE, C_RING_SIGMA, C_RING_SAFETY = 21, 22, 23, 24
C_SIMPLE_LOWER, C_SIMPLE_UPPER, C_SIMPLE_MAX_RANGE, C_GOAL_STEP = 25, 26, 27, 28
N_CONSTANTS = 29

# Bits of the flags word (RewardModel._flags).
F_NORMALISE_DD = 1  # drone_drone divided by its peak and clipped
F_NORMALISE_DC = 2  # drone_cattle likewise
F_SIMPLE = 4  # drone_drone_simple weighted (else 0)
F_TEAM = 8  # reward.team_average
F_RING = 16  # the ring terms computed
F_ALIVE = 32  # alive weighted (else 0)
F_ENCLOSURE = 64  # enclosure weighted (else 0)
F_GOAL = 128  # the goal terms weighted (else 0)
F_DD_BONUS = 256  # drone_drone's distance bonus is not 0
# Which optional inputs were given (else their default), bits of the ``given`` argument of terms.
G_TIME_LIMIT, G_SUCCESS, G_SHIELD_CHANGED, G_SHIELD_CHANGE = 1, 2, 4, 8

# Term indices, in herdctl.env.reward_model.TERM_NAMES order.
(
    T_CENTROID,
    T_DRONE_DRONE,
    T_DRONE_CATTLE,
    T_CENTRING,
    T_TERMINAL_CENTROID,
    T_TERMINAL_HERDING,
    T_FAILURE,
    T_RING,
    T_RING_SPACING,
    T_ENCLOSURE,
    T_PROXIMITY,
    T_ALIVE,
    T_TIME_LIMIT,
    T_SIMPLE,
    T_TERMINAL_SUCCESS,
    T_SHIELD_INTERVENTION,
    T_SHIELD_CHANGE,
    T_GOAL_PROGRESS,
    T_GOAL_FRACTION,
) = range(19)
N_TERMS = 19


def sin_table(slots: int) -> np.ndarray:
    """``np.sin(pi / n)`` for ``n = 1 .. slots`` (index ``n - 1``): the ring spacing's sines, by NumPy, so
    that they are the bits :func:`herdctl.env.rewards.ring_spacing` computes for ``n`` active drones."""
    return np.sin(np.pi / np.arange(1, max(slots, 1) + 1, dtype=float))


@compiled
def _row_sum(a, lo, n):  # type: ignore[no-untyped-def]
    """``a[lo : lo + n].sum()`` of a 1-d float64 array in NumPy's order (pairwise summation, added to the
    reduction's start, +0.0: a row of negative zeros sums to +0.0, as there)."""
    return 0.0 + _pairwise(a, lo, n) if n > 0 else 0.0


@compiled
def _leaf(a, lo, n):  # type: ignore[no-untyped-def]
    """NumPy's pairwise summation of ``a[lo : lo + n]`` for ``1 <= n <= 128``: sequential below 8 values, else
    eight interleaved partial sums added as a tree, then the remainder."""
    if n < 8:
        res = a[lo]
        for i in range(1, n):
            res += a[lo + i]
        return res
    r0, r1, r2, r3 = a[lo], a[lo + 1], a[lo + 2], a[lo + 3]
    r4, r5, r6, r7 = a[lo + 4], a[lo + 5], a[lo + 6], a[lo + 7]
    body = n - n % 8
    for i in range(8, body, 8):
        r0 += a[lo + i]
        r1 += a[lo + i + 1]
        r2 += a[lo + i + 2]
        r3 += a[lo + i + 3]
        r4 += a[lo + i + 4]
        r5 += a[lo + i + 5]
        r6 += a[lo + i + 6]
        r7 += a[lo + i + 7]
    res = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
    for i in range(body, n):
        res += a[lo + i]
    return res


@compiled
def _pairwise(a, lo, n):  # type: ignore[no-untyped-def]
    """NumPy's pairwise summation of ``a[lo : lo + n]`` (``n >= 1``): past 128 values the sum of the two
    halves' (the first a multiple of 8 long), each summed the same way. Its recursion is walked with a stack
    here (numba's disk cache does not take recursive functions)."""
    if n <= 128:
        return _leaf(a, lo, n)
    starts = np.empty(64, dtype=np.int64)
    sizes = np.empty(64, dtype=np.int64)
    stage = np.zeros(64, dtype=np.int64)  # 0: left half next, 1: right half next, 2: add the two
    values = np.empty(64)
    top, done = 0, 0
    starts[0], sizes[0] = lo, n
    while top >= 0:
        first, size = starts[top], sizes[top]
        if size <= 128:
            values[done] = _leaf(a, first, size)
            done += 1
            top -= 1
            continue
        half = size // 2
        half -= half % 8
        if stage[top] == 2:
            values[done - 2] = values[done - 2] + values[done - 1]
            done -= 1
            top -= 1
            continue
        stage[top] += 1
        offset = 0 if stage[top] == 1 else half
        top += 1
        starts[top] = first + offset
        sizes[top] = half if offset == 0 else size - half
        stage[top] = 0
    return values[0]


@compiled
def _clip1(x):  # type: ignore[no-untyped-def]
    """``np.clip(x, -1.0, 1.0)`` of one float (NaN stays NaN)."""
    if x < -1.0:
        return -1.0
    if x > 1.0:
        return 1.0
    return x


@compiled
def _maximum(a, b):  # type: ignore[no-untyped-def]
    """``np.maximum(a, b)`` of two floats (NaN in ``a`` propagates, as there)."""
    return a if (a >= b or a != a) else b


@compiled
def _minimum(a, b):  # type: ignore[no-untyped-def]
    """``np.minimum(a, b)`` of two floats (NaN in ``a`` propagates, as there)."""
    return a if (a <= b or a != a) else b


@compiled
def _block(slots, kd, kc, ks, ring):  # type: ignore[no-untyped-def]
    """Exponents per world in the flat layout (see the module's docstring)."""
    return slots * (kd + 3 * kc + ((1 + ks) if ring else 0))


@compiled
def exponents(  # type: ignore[no-untyped-def]
    neighbour_distance,
    neighbour_valid,
    cow_distance,
    centroid_distance,
    mask,
    drone_xy,
    cattle_xy,
    herd,
    c,
    flags,
    kd,
    kc,
    ks,
    sines,
):
    """The arguments of every ``exp`` the reward takes, in the flat layout.

    :param neighbour_distance: ``(W, D, K)`` m, nearest first (inf where absent), ``K >= kd, ks``.
    :param neighbour_valid: ``(W, D, K)`` bool.
    :param cow_distance: ``(W, D, M)`` m, ``M >= kc``.
    :param centroid_distance: ``(W,)`` m.
    :param mask: ``(W, D)`` bool.
    :param drone_xy, cattle_xy, herd: ``(W, D, 2)``, ``(W, n, 2)``, ``(W, 2)`` m (read with the ring terms).
    :param c: the constants (``C_*``); ``flags``: the ``F_*`` bits.
    :param sines: :func:`sin_table` of at least ``D`` rows.
    :return: ``(W * block + W,)`` float64.
    """
    worlds, slots = mask.shape
    ring = (flags & F_RING) != 0
    block = _block(slots, kd, kc, ks, ring)
    args = np.empty(worlds * block + worlds)
    d_star_dd, sigma = c[C_DD_D_STAR], c[C_DD_SIGMA]
    dc_d, near_div, close_div, neg_lam = c[C_DC_D], c[C_DC_NEAR_DIV], c[C_DC_CLOSE_DIV], c[C_DC_NEG_LAM]
    for w in range(worlds):
        base = w * block
        for i in range(slots):
            for k in range(kd):  # drone_drone: exp(-0.5 z z), z = (r - d*) / sigma
                r = neighbour_distance[w, i, k] if neighbour_valid[w, i, k] else 0.0
                z = (r - d_star_dd) / sigma
                args[base + i * kd + k] = -0.5 * z * z
        at = base + slots * kd
        for i in range(slots):
            for k in range(kc):  # drone_cattle: near (two) and far exponents
                r = cow_distance[w, i, k]
                t = r - dc_d
                args[at] = -(t * t) / near_div
                args[at + 1] = -(r * r) / close_div
                args[at + 2] = neg_lam * r
                at += 3
        if ring:
            hx, hy = herd[w, 0], herd[w, 1]
            far = -np.inf
            for q in range(cattle_xy.shape[1]):
                dx = cattle_xy[w, q, 0] - hx
                dy = cattle_xy[w, q, 1] - hy
                d2 = dx * dx + dy * dy
                if d2 > far or d2 != d2:  # np.max: NaN propagates
                    far = d2 if far == far else far
            rad = np.sqrt(far) + c[C_RING_STANDOFF]
            count = 0
            for i in range(slots):
                count += 1 if mask[w, i] else 0
            ds = 2.0 * rad * sines[count - 1] if count >= 2 else 0.0
            width = _maximum(c[C_RING_SIGMA] * ds, 1e-9)
            for i in range(slots):
                dx = drone_xy[w, i, 0] - hx
                dy = drone_xy[w, i, 1] - hy
                args[at + i] = -abs(np.sqrt(dx * dx + dy * dy) - rad) / c[C_RING_SCALE]
            at += slots
            for i in range(slots):
                for k in range(ks):
                    r = neighbour_distance[w, i, k] if neighbour_valid[w, i, k] else 0.0
                    z = (r - ds) / width
                    args[at + i * ks + k] = -0.5 * z * z
        args[worlds * block + w] = -centroid_distance[w] / c[C_CENTRING_SCALE]
    return args


@compiled
def terms(  # type: ignore[no-untyped-def]
    exps,
    neighbour_distance,
    neighbour_valid,
    cow_distance,
    centroid_distance,
    previous_centroid_distance,
    bonus_centroid,
    bonus_herding,
    failed,
    time_limit,
    bonus_success,
    enclosed_fraction,
    shield_changed,
    shield_change,
    goal_distance,
    previous_goal_distance,
    goal_fraction,
    mask,
    c,
    flags,
    given,
    kd,
    kc,
    ks,
    weights,
):
    """Every term ``(N_TERMS, W, D)`` and the weighted total ``(W, D)`` from ``exps = np.exp(args)`` of
    :func:`exponents`, as :meth:`herdctl.env.reward_model.RewardModel.compute_numpy` gives them.

    Inputs as that method's (``(W,)`` per world, ``(W, D)`` per drone); an optional one not ``given`` (bits
    ``G_*``) or not needed by ``flags`` may be any array of the right rank. ``weights`` ``(N_TERMS,)``.
    """
    worlds, slots = mask.shape
    ring = (flags & F_RING) != 0
    block = _block(slots, kd, kc, ks, ring)
    out = np.zeros((N_TERMS, worlds, slots))
    total = np.zeros((worlds, slots))
    row = np.empty(max(kd, kc, ks, slots, 1))
    dd_peak, dc_peak = c[C_DD_PEAK], c[C_DC_PEAK]
    normalise_dd = (flags & F_NORMALISE_DD) != 0
    normalise_dc = (flags & F_NORMALISE_DC) != 0
    simple = (flags & F_SIMPLE) != 0
    world = np.zeros(N_TERMS)  # one world's per-world terms, broadcast over its drones below
    for w in range(worlds):
        base = w * block
        centroid = _clip1(
            c[C_CENTROID_GAIN] * (previous_centroid_distance[w] - centroid_distance[w]) / c[C_CENTROID_MAX]
        )
        world[T_CENTROID] = centroid
        world[T_CENTRING] = exps[worlds * block + w]
        world[T_TERMINAL_CENTROID] = bonus_centroid[w]
        world[T_TERMINAL_HERDING] = bonus_herding[w]
        world[T_TERMINAL_SUCCESS] = bonus_success[w] if given & G_SUCCESS else 0.0
        world[T_FAILURE] = -(1.0 if failed[w] else 0.0)
        world[T_TIME_LIMIT] = -(1.0 if time_limit[w] else 0.0) if given & G_TIME_LIMIT else 0.0
        world[T_ENCLOSURE] = enclosed_fraction[w]
        if flags & F_GOAL:
            world[T_GOAL_PROGRESS] = _clip1((previous_goal_distance[w] - goal_distance[w]) / c[C_GOAL_STEP])
            world[T_GOAL_FRACTION] = goal_fraction[w]
        for i in range(slots):
            m = 1.0 if mask[w, i] else 0.0
            for t in (
                T_CENTROID,
                T_CENTRING,
                T_TERMINAL_CENTROID,
                T_TERMINAL_HERDING,
                T_TERMINAL_SUCCESS,
                T_FAILURE,
                T_TIME_LIMIT,
            ):
                out[t, w, i] = world[t] * m
            # drone_drone: mean over the valid neighbours of eq. (4), normalised
            valid = 0
            for k in range(kd):
                ok = neighbour_valid[w, i, k]
                valid += 1 if ok else 0
                r = neighbour_distance[w, i, k] if ok else 0.0
                attraction = exps[base + i * kd + k]
                collision = -c[C_DD_P_COLL] * _maximum(1.0 - r / c[C_DD_R_COLL], 0.0)
                long_range = _maximum(r - c[C_DD_R_L], 0.0) * c[C_DD_LONG_SCALE]
                value = attraction + collision + c[C_DD_LONG_GAIN] * long_range
                if flags & F_DD_BONUS:
                    value = value + c[C_DD_BONUS] * (1.0 - abs(r - c[C_DD_D_STAR]))
                if normalise_dd:
                    value = _clip1(value / dd_peak)
                row[k] = value * (1.0 if ok else 0.0)
            out[T_DRONE_DRONE, w, i] = _row_sum(row, 0, kd) / max(valid, 1) * m
            # drone_drone_simple: the authors' piecewise-linear spacing, same neighbours
            if simple:
                lower, upper = c[C_SIMPLE_LOWER], c[C_SIMPLE_UPPER]
                for k in range(kd):
                    ok = neighbour_valid[w, i, k]
                    r = neighbour_distance[w, i, k] if ok else 0.0
                    if r < lower:
                        value = -1.0 + 2.0 * r / lower
                    elif r > upper:
                        value = 1.0 - 2.0 * (r - upper) / (c[C_SIMPLE_MAX_RANGE] - upper)
                    else:
                        value = 1.0
                    row[k] = value * (1.0 if ok else 0.0)
                out[T_SIMPLE, w, i] = _row_sum(row, 0, kd) / max(valid, 1) * m
            # drone_cattle: mean over the nearest cows of eq. (2), normalised
            at = base + slots * kd + i * kc * 3
            for k in range(kc):
                r = cow_distance[w, i, k]
                if r <= c[C_DC_R0]:
                    value = c[C_DC_A] * exps[at + 3 * k] - c[C_DC_B] * exps[at + 3 * k + 1]
                else:
                    value = c[C_DC_CONT] * exps[at + 3 * k + 2]
                row[k] = _clip1(value / dc_peak) if normalise_dc else value
            out[T_DRONE_CATTLE, w, i] = _row_sum(row, 0, kc) / kc * m
            if ring:
                at = base + slots * (kd + 3 * kc)
                out[T_RING, w, i] = exps[at + i] * m
                at += slots
                valid = 0
                for k in range(ks):
                    ok = neighbour_valid[w, i, k]
                    valid += 1 if ok else 0
                    row[k] = exps[at + i * ks + k] * (1.0 if ok else 0.0)
                out[T_RING_SPACING, w, i] = _row_sum(row, 0, ks) / max(valid, 1) * m
                gap = _maximum(1.0 - neighbour_distance[w, i, 0] / c[C_RING_SAFETY], 0.0)
                out[T_PROXIMITY, w, i] = -(gap * gap) * m
            if flags & F_ENCLOSURE:
                out[T_ENCLOSURE, w, i] = world[T_ENCLOSURE] * m
            if flags & F_ALIVE:
                out[T_ALIVE, w, i] = m
            if given & G_SHIELD_CHANGED:
                out[T_SHIELD_INTERVENTION, w, i] = -((1.0 if shield_changed[w, i] else 0.0) * m)
            if given & G_SHIELD_CHANGE:
                out[T_SHIELD_CHANGE, w, i] = -_minimum(shield_change[w, i], 1.0) * m
            if flags & F_GOAL:
                out[T_GOAL_PROGRESS, w, i] = world[T_GOAL_PROGRESS] * m
                out[T_GOAL_FRACTION, w, i] = world[T_GOAL_FRACTION] * m
        if flags & F_TEAM:  # every drone its team's mean of the spacing terms
            count = 0.0
            for i in range(slots):
                count += 1.0 if mask[w, i] else 0.0
            for t in (T_DRONE_DRONE, T_DRONE_CATTLE, T_SIMPLE):
                for i in range(slots):
                    row[i] = out[t, w, i] * (1.0 if mask[w, i] else 0.0)
                mean = _row_sum(row, 0, slots) / max(count, 1.0)
                for i in range(slots):
                    out[t, w, i] = mean * (1.0 if mask[w, i] else 0.0)
        for i in range(slots):  # sum(weight x term) in TERM_NAMES order, from 0
            value = 0.0
            for t in range(N_TERMS):
                if weights[t] != 0.0:
                    value = value + weights[t] * out[t, w, i]
            total[w, i] = value
    return out, total
