"""The world step's per-pair loops, compiled: the cows' alpha lattice, the drones' push on the cows, and each
drone's distances to the other drones and to the cows (issue 16: one world of 200 cows x 24 drones).

At farm scale a step's NumPy code spends its time on temporaries and on the hundreds of small calls around
them, not on arithmetic: the lattice's pair terms alone were a dozen array expressions over every pair. The
loops here compute the same quantities pair by pair, compiled by numba (``@njit``), with the same
floating-point operations in the same order as the NumPy code they replace, so that a trajectory keeps its
bits (``tests/test_rollout_reference.py`` pins seeded rollouts recorded before them):

- only ``+ - * /``, ``sqrt`` (correctly rounded in both) and ``cos`` (NumPy's float64 ``cos`` is the C
  library's, as numba's). ``exp``, ``arctan2`` and ``log`` stay in NumPy: on this CPU NumPy takes SIMD
  versions of them whose last bit differs from the C library's in a few per cent of arguments;
- no sums over an axis: NumPy's ``sum`` adds in an order of its own (pairwise, SIMD), so the loops write the
  per-pair products and the caller sums them with NumPy, as before; the lattice's per-cow sums are
  :func:`numpy.bincount`'s, which adds in the order of its input, and the loop adds in that order.

Compiled on first use and cached on disk as :mod:`herdctl.world.shield_kernel`'s loop is.
"""

from __future__ import annotations

import math

import numpy as np

from herdctl.jit import compiled


@compiled
def lattice_pairs(pos, vel, i, j, constants, out):  # type: ignore[no-untyped-def]
    """Paper eq. (1)'s alpha term of the cow pairs ``(i[p], j[p])`` (flat indices into ``pos.reshape(-1,
    2)``), summed per cow into ``out`` ``(W * n, 2)`` (overwritten), m/s^2.

    Per pair, :meth:`herdctl.world.cattle.FlockingModel.pair_weights` and the contribution
    ``c = c1a w q_ij + c2a a p_ij`` to cow ``i`` (``-c`` to cow ``j``); a pair at distance 0 repels along x.
    The sums follow :func:`numpy.bincount` over ``concatenate([i, j])`` with weights ``[c, -c]``: every
    ``+c`` in pair order, then every ``-c``.

    :param pos: ``(W * n, 2)`` cow positions, m.
    :param vel: ``(W * n, 2)`` cow velocities, m/s.
    :param i: ``(P,)`` int64, each pair's first cow.
    :param j: ``(P,)`` int64, each pair's second cow.
    :param constants: floats ``(eps, r_alpha, h, d_alpha, phi_c, a + b, a - b, c1a, c2a)``: the
        sigma-norm's epsilon, the sigma-norms of the range and of the lattice distance, the bump's ``h``,
        ``phi``'s ``c``, ``a + b`` and ``a - b`` of ``phi``, and the gains ``c1a`` (1/s^2) and ``c2a``
        (1/s) (:class:`herdctl.world.cattle.FlockingModel`).
    :param out: ``(W * n, 2)`` float64, overwritten with the sums, m/s^2.
    """
    eps, r_alpha, bump_h, d_alpha, phi_c, phi_sum, phi_diff, gradient_gain, consensus_gain = constants
    count = i.size
    cx = np.empty(count)
    cy = np.empty(count)
    fall = 1.0 - bump_h
    for p in range(count):
        a_, b_ = i[p], j[p]
        qx = pos[b_, 0] - pos[a_, 0]
        qy = pos[b_, 1] - pos[a_, 1]
        d2 = qx * qx + qy * qy
        root = np.sqrt(1.0 + eps * d2)
        z = (root - 1.0) / eps
        x = z / r_alpha
        if x < bump_h:
            bump = 1.0
        else:
            bump = 0.5 * (1.0 + math.cos(math.pi * (min(x, 1.0) - bump_h) / fall))
        s = z - d_alpha + phi_c
        phi = 0.5 * (phi_sum * s / np.sqrt(1.0 + s * s) + phi_diff)
        weight = bump * phi / root
        if d2 == 0.0:
            qx = 1.0
        px = vel[b_, 0] - vel[a_, 0]
        py = vel[b_, 1] - vel[a_, 1]
        gw = gradient_gain * weight
        ca = consensus_gain * bump
        cx[p] = gw * qx + ca * px
        cy[p] = gw * qy + ca * py
    out[:] = 0.0
    for p in range(count):
        out[i[p], 0] += cx[p]
        out[i[p], 1] += cy[p]
    for p in range(count):
        out[j[p], 0] += -cx[p]
        out[j[p], 1] += -cy[p]


@compiled
def near_pairs(pos, r2):  # type: ignore[no-untyped-def]
    """The pairs of cows closer than ``sqrt(r2)`` m, ``(i, j)`` flat indices into ``pos.reshape(-1, 2)``, in
    world, then ``i``, then ``j`` order, ``i < j``: what :meth:`FlockingModel.neighbour_pairs`'s vectorised
    test gives, from ``pos`` ``(W, n, 2)``."""
    worlds, n, _ = pos.shape
    count = 0
    for w in range(worlds):  # one pass to count, one to fill: no array grown in the loop
        for a in range(n):
            ax, ay = pos[w, a, 0], pos[w, a, 1]
            for b in range(a + 1, n):
                dx = pos[w, b, 0] - ax
                dy = pos[w, b, 1] - ay
                if dx * dx + dy * dy < r2:
                    count += 1
    ii = np.empty(count, dtype=np.int64)
    jj = np.empty(count, dtype=np.int64)
    k = 0
    for w in range(worlds):
        for a in range(n):
            ax, ay = pos[w, a, 0], pos[w, a, 1]
            for b in range(a + 1, n):
                dx = pos[w, b, 0] - ax
                dy = pos[w, b, 1] - ay
                if dx * dx + dy * dy < r2:
                    ii[k] = w * n + a
                    jj[k] = w * n + b
                    k += 1
    return ii, jj


@compiled
def _cell_pairs(pos, w, r2, cell, start, members, order, fill, ii, jj, k):  # type: ignore[no-untyped-def]
    """World ``w``'s pairs closer than ``sqrt(r2)``, found through a grid of square cells of side ``cell``
    (at least the range) and written to ``ii``, ``jj`` from ``k`` on in ``i``, then ``j`` order (only
    counted where ``fill`` is False); returns the new ``k``. ``start``, ``members``, ``order`` are
    work arrays the caller sizes."""
    n = pos.shape[1]
    x0 = y0 = np.inf
    for a in range(n):
        x0 = min(x0, pos[w, a, 0])
        y0 = min(y0, pos[w, a, 1])
    cols = 0
    rows = 0
    for a in range(n):
        cols = max(cols, int((pos[w, a, 0] - x0) / cell) + 1)
        rows = max(rows, int((pos[w, a, 1] - y0) / cell) + 1)
    cells = cols * rows
    start[: cells + 1] = 0
    for a in range(n):  # counting sort by cell, each cell's cows in index order
        c = int((pos[w, a, 1] - y0) / cell) * cols + int((pos[w, a, 0] - x0) / cell)
        members[a] = c
        start[c + 1] += 1
    for c in range(cells):
        start[c + 1] += start[c]
    for a in range(n):
        c = members[a]
        order[start[c]] = a
        start[c] += 1
    for c in range(cells, 0, -1):
        start[c] = start[c - 1]
    start[0] = 0
    found = np.empty(n, dtype=np.int64)
    base = w * n
    for a in range(n):
        ax, ay = pos[w, a, 0], pos[w, a, 1]
        c = members[a]
        row, col = c // cols, c % cols
        m = 0
        for r in range(max(row - 1, 0), min(row + 2, rows)):
            for q in range(max(col - 1, 0), min(col + 2, cols)):
                cc = r * cols + q
                for t in range(start[cc], start[cc + 1]):
                    b = order[t]
                    if b > a:
                        dx = pos[w, b, 0] - ax
                        dy = pos[w, b, 1] - ay
                        if dx * dx + dy * dy < r2:
                            found[m] = b
                            m += 1
        if fill:
            for u in range(1, m):  # insertion sort: a handful of neighbours
                v = found[u]
                t = u - 1
                while t >= 0 and found[t] > v:
                    found[t + 1] = found[t]
                    t -= 1
                found[t + 1] = v
            for u in range(m):
                ii[k + u] = base + a
                jj[k + u] = base + found[u]
        k += m
    return k


@compiled
def grid_pairs(pos, r2, reach):  # type: ignore[no-untyped-def]
    """:func:`near_pairs`'s pairs, in its order (the same arrays), found through a grid of cells of side
    ``reach`` (a little over the range, so that rounding never puts two cows in range two cells apart), or
    wider where the herd spreads over more than about ``n`` cells: work in proportion to the neighbours,
    not to ``n^2``. A world whose cows are not all finite is tested pair by pair."""
    worlds, n, _ = pos.shape
    side = int(math.sqrt(n)) + 1
    start = np.empty(side * side + 2 * side + 2, dtype=np.int64)
    members = np.empty(n, dtype=np.int64)
    order = np.empty(n, dtype=np.int64)
    cells = np.empty(worlds)
    none = np.empty(0, dtype=np.int64)
    total = 0
    for w in range(worlds):
        lo_x = lo_y = np.inf
        hi_x = hi_y = -np.inf
        for a in range(n):
            lo_x, hi_x = min(lo_x, pos[w, a, 0]), max(hi_x, pos[w, a, 0])
            lo_y, hi_y = min(lo_y, pos[w, a, 1]), max(hi_y, pos[w, a, 1])
        extent = max(hi_x - lo_x, hi_y - lo_y)
        cells[w] = max(reach, extent / (side - 1)) if extent < np.inf else np.nan
        if cells[w] == cells[w]:
            total = _cell_pairs(pos, w, r2, cells[w], start, members, order, False, none, none, total)
        else:
            ii, _ = near_pairs(pos[w : w + 1], r2)
            total += ii.size
    ii = np.empty(total, dtype=np.int64)
    jj = np.empty(total, dtype=np.int64)
    k = 0
    for w in range(worlds):
        if cells[w] == cells[w]:
            k = _cell_pairs(pos, w, r2, cells[w], start, members, order, True, ii, jj, k)
        else:
            pi, pj = near_pairs(pos[w : w + 1], r2)
            ii[k : k + pi.size] = pi + w * n
            jj[k : k + pj.size] = pj + w * n
            k += pi.size
    return ii, jj


@compiled
def drone_push_terms(  # type: ignore[no-untyped-def]
    pos, drone_pos, drone_mask, gain, softening, cutoff, nearest, px, py, closest, away
):
    """The drones' push on every cow, per cow and drone, for an inverse-distance law
    (``drone_repulsion_power = 1``): writes ``px``, ``py`` ``(W, n, D)``, the push's components of each
    drone (the caller sums them over drones with NumPy, as :meth:`FlockingModel.drone_push` did), and with
    ``nearest`` each cow's distance to its nearest flying drone ``closest`` ``(W, n)`` (inf without one)
    and the unit vector from it ``away`` ``(W, n, 2)`` (0 without one).

    ``push = gain (1 / (d + s) - cutoff)`` along the unit vector away from the drone, clipped at 0 (it is
    positive exactly inside the radius ``R``; ``cutoff = 1 / (R + s)``), 0 for a drone that does not fly.

    :param pos: ``(W, n, 2)`` cow positions, m.
    :param drone_pos: ``(W, D, 2)`` drone positions, m.
    :param drone_mask: ``(W, D)`` bool, the drones that fly.
    :param gain: the push's gain, m^2/s^2.
    :param softening: ``s``, m.
    :param cutoff: ``1 / (R + s)``, 1/m.
    :param nearest: whether to write ``closest`` and ``away`` (else they may be empty).
    """
    worlds, n, _ = pos.shape
    slots = drone_pos.shape[1]
    for w in range(worlds):
        for c in range(n):
            cx, cy = pos[w, c, 0], pos[w, c, 1]
            best = np.inf
            # Without a flying drone NumPy's argmin picks slot 0 (all inf): its vector, times 0, as there.
            bx = cx - drone_pos[w, 0, 0]
            by = cy - drone_pos[w, 0, 1]
            for d in range(slots):
                dx = cx - drone_pos[w, d, 0]
                dy = cy - drone_pos[w, d, 1]
                dist = np.sqrt(dx * dx + dy * dy)
                magnitude = gain * (1.0 / (dist + softening) - cutoff)
                if not magnitude > 0.0:  # np.maximum(magnitude, 0.0); NaN stays NaN
                    magnitude = magnitude if magnitude != magnitude else 0.0
                if drone_mask[w, d]:
                    if nearest and dist < best:
                        best, bx, by = dist, dx, dy
                else:
                    magnitude *= 0.0
                magnitude /= max(dist, 1e-12)
                px[w, c, d] = magnitude * dx
                py[w, c, d] = magnitude * dy
            if nearest:
                closest[w, c] = best
                scale = 1.0 / max(best, 1e-12) if best < np.inf else 0.0
                away[w, c, 0] = bx * scale
                away[w, c, 1] = by * scale


@compiled
def nearest_keys(drone_pos, drone_mask, cattle_pos, drone_cols, drone_bits, cow_bits):  # type: ignore[no-untyped-def]
    """The sort keys of each drone's distances to the other drones ``(W, D, drone_cols)`` and to the cows
    ``(W, D, n)``, int64: the squared distance's IEEE bits with the column in the low ``*_bits`` mantissa
    bits (inf for itself, for a drone that does not fly and for the padding columns past ``D``). Sorted as
    integers, a row lists its columns nearest first, ties by column
    (:func:`herdctl.env.observation.geometry`).

    :param drone_pos: ``(W, D, 2)`` drone positions, m.
    :param drone_mask: ``(W, D)`` bool, the drones that fly.
    :param cattle_pos: ``(W, n, 2)`` cow positions, m.
    :param drone_cols: columns of the drone keys, ``D`` or more (padding).
    :param drone_bits: low bits holding the drone column.
    :param cow_bits: low bits holding the cow column.
    """
    worlds, slots, _ = drone_pos.shape
    n = cattle_pos.shape[1]
    drones = np.empty((worlds, slots, drone_cols))
    cows = np.empty((worlds, slots, n))
    for w in range(worlds):
        for i in range(slots):
            x, y = drone_pos[w, i, 0], drone_pos[w, i, 1]
            for j in range(drone_cols):
                if j < slots and j != i and drone_mask[w, j]:
                    dx = drone_pos[w, j, 0] - x
                    dy = drone_pos[w, j, 1] - y
                    drones[w, i, j] = dx * dx + dy * dy
                else:
                    drones[w, i, j] = np.inf
            for c in range(n):
                dx = cattle_pos[w, c, 0] - x
                dy = cattle_pos[w, c, 1] - y
                cows[w, i, c] = dx * dx + dy * dy
    drone_keys = drones.view(np.int64)
    cow_keys = cows.view(np.int64)
    low = (1 << drone_bits) - 1
    for w in range(worlds):
        for i in range(slots):
            for j in range(drone_cols):
                drone_keys[w, i, j] = (drone_keys[w, i, j] & ~low) | j
    low = (1 << cow_bits) - 1
    for w in range(worlds):
        for i in range(slots):
            for c in range(n):
                cow_keys[w, i, c] = (cow_keys[w, i, c] & ~low) | c
    return drone_keys, cow_keys


@compiled
def nearest_vectors(  # type: ignore[no-untyped-def]
    drone_pos, drone_mask, cattle_pos, drone_keys, cow_keys, drone_bits, cow_bits, k_drones, k_cows
):
    """From the sorted keys of :func:`nearest_keys`: the ``k_drones`` nearest other flying drones of each
    drone (``dx``, ``dy`` ``p_j - p_i`` in m, 0 where absent; distance, inf where absent; valid; slot, 0
    where absent) and its ``k_cows`` nearest cows (``dx``, ``dy`` cow minus drone, m; distance, m), each
    ``(W, D, k)``, as :func:`herdctl.env.observation.geometry` gathers them."""
    worlds, slots, _ = drone_pos.shape
    shape = (worlds, slots, k_drones)
    ndx = np.empty(shape)
    ndy = np.empty(shape)
    nd = np.empty(shape)
    valid = np.empty(shape, dtype=np.bool_)
    index = np.empty(shape, dtype=np.int64)
    cshape = (worlds, slots, k_cows)
    cdx = np.empty(cshape)
    cdy = np.empty(cshape)
    cd = np.empty(cshape)
    low = (1 << drone_bits) - 1
    cow_low = (1 << cow_bits) - 1
    for w in range(worlds):
        for i in range(slots):
            x, y = drone_pos[w, i, 0], drone_pos[w, i, 1]
            for k in range(k_drones):
                j = drone_keys[w, i, k] & low
                dx = dy = 0.0
                if j < slots and j != i and drone_mask[w, j]:
                    dx = drone_pos[w, j, 0] - x
                    dy = drone_pos[w, j, 1] - y
                    d2 = dx * dx + dy * dy
                    ok = d2 < np.inf
                else:
                    d2 = np.inf
                    ok = False
                valid[w, i, k] = ok
                ndx[w, i, k] = dx if ok else 0.0
                ndy[w, i, k] = dy if ok else 0.0
                nd[w, i, k] = np.sqrt(d2)
                index[w, i, k] = j if ok else 0
            for k in range(k_cows):
                c = cow_keys[w, i, k] & cow_low
                dx = cattle_pos[w, c, 0] - x
                dy = cattle_pos[w, c, 1] - y
                cdx[w, i, k] = dx
                cdy[w, i, k] = dy
                cd[w, i, k] = np.sqrt(dx * dx + dy * dy)
    return ndx, ndy, nd, valid, index, cdx, cdy, cd


@compiled
def goal_metrics(cattle_pos, goal_centre, radius, herd_centroid):  # type: ignore[no-untyped-def]
    """The drive task's per-world paddock measures in one pass over the cows (task=drive, issue 16): the
    share of each world's herd inside its goal paddock, :func:`herdctl.metrics.goal_fraction`, and the herd
    centroid's distance to the paddock's centre,
    :meth:`herdctl.env.core.HerdingEnvCore._goal_distance`, both ``(W,)`` and both the NumPy code's bits
    (a cow is in where ``dx dx + dy dy <= radius radius``; the share is the count over ``n``, as the mean of
    the bools is).

    :param cattle_pos: ``(W, n, 2)`` m.
    :param goal_centre: ``(W, 2)`` m.
    :param radius: the paddock's radius, m.
    :param herd_centroid: ``(W, 2)`` m.
    """
    worlds, n, _ = cattle_pos.shape
    fraction = np.empty(worlds)
    distance = np.empty(worlds)
    r2 = radius * radius
    for w in range(worlds):
        gx, gy = goal_centre[w, 0], goal_centre[w, 1]
        inside = 0
        for q in range(n):
            dx = cattle_pos[w, q, 0] - gx
            dy = cattle_pos[w, q, 1] - gy
            inside += 1 if dx * dx + dy * dy <= r2 else 0
        fraction[w] = inside / n
        dx = herd_centroid[w, 0] - gx
        dy = herd_centroid[w, 1] - gy
        distance[w] = np.sqrt(dx * dx + dy * dy)
    return fraction, distance


@compiled
def write_disc(view, dx, dy, distance, scale):  # type: ignore[no-untyped-def]
    """``view[w, i, k] = (dx, dy)[w, i, k] / max(distance[w, i, k], scale)``, rounded to ``view``'s float32:
    a vector over ``scale`` scaled down onto the unit disc when longer, 0 where ``distance`` is inf
    (:func:`herdctl.env.observation._write_disc`). ``view`` ``(W, D, k, 2)``, the others ``(W, D, k)``."""
    worlds, slots, count, _ = view.shape
    for w in range(worlds):
        for i in range(slots):
            for k in range(count):
                d = distance[w, i, k]
                # np.maximum: NaN propagates
                factor = 1.0 / (d if d >= scale or d != d else scale)
                view[w, i, k, 0] = dx[w, i, k] * factor
                view[w, i, k, 1] = dy[w, i, k] * factor


@compiled
def write_observation(  # type: ignore[no-untyped-def]
    out,
    own_state,
    own_offset,
    own_scale,
    mask,
    at,
    ndx,
    ndy,
    nd,
    valid,
    index,
    drone_range,
    speed_scale,
    cdx,
    cdy,
    cd,
    cattle_range,
    action_buffer,
    goal_dxy,
):
    """Every slice of :meth:`herdctl.env.observation.ObservationBuilder.write`'s observation in one pass,
    each value computed as its NumPy code computes it and rounded to ``out``'s float32 once, padded slots
    all zero.

    :param out: ``(W, D, obs_size)`` float32, written.
    :param own_state: ``(W, D, 10)``, written as ``clip((s - own_offset) * own_scale, -1, 1)`` (both
        ``(10,)``).
    :param mask: ``(W, D)`` bool, the drones that fly.
    :param at: int64 offsets of the slices, -1 where the layout has none: own state, neighbour vectors,
        neighbour flags, neighbour velocities, cattle vectors, action buffer, active flag; then the
        neighbour and cow counts ``k``, ``m``; then the goal vector (``obs.goal``, task=drive).
    :param ndx, ndy, nd, valid, index: ``(W, D, >= k)`` the geometry's neighbours (``speed_scale``: the
        relative velocity's ``1 / (2 top speed)``); ``cdx, cdy, cd``: ``(W, D, >= m)`` its cows.
    :param drone_range, cattle_range: the vectors' scales, m (scaled down onto the unit disc past them).
    :param action_buffer: ``(W, D, B, 2)`` past actions, newest first.
    :param goal_dxy: ``(W, D, 2)`` the goal paddock's centre minus each drone's position, m, over
        ``cattle_range`` onto the unit disc as the cows (read only with a goal slice: any 3-d array without).
    """
    worlds, slots, size = out.shape
    own_at, neighbour_at, flag_at, velocity_at, cattle_at, buffer_at, active_at, k, m = (
        at[0],
        at[1],
        at[2],
        at[3],
        at[4],
        at[5],
        at[6],
        at[7],
        at[8],
    )
    goal_at = at[9]
    steps = action_buffer.shape[2]
    for w in range(worlds):
        for i in range(slots):
            if not mask[w, i]:
                for q in range(size):
                    out[w, i, q] = 0.0
                continue
            for q in range(own_state.shape[2]):
                v = (own_state[w, i, q] - own_offset[q]) * own_scale[q]
                out[w, i, own_at + q] = -1.0 if v < -1.0 else (1.0 if v > 1.0 else v)  # np.clip
            if neighbour_at >= 0:
                for j in range(k):
                    d = nd[w, i, j]
                    factor = 1.0 / (d if d >= drone_range or d != d else drone_range)  # np.maximum
                    out[w, i, neighbour_at + 2 * j] = ndx[w, i, j] * factor
                    out[w, i, neighbour_at + 2 * j + 1] = ndy[w, i, j] * factor
                if flag_at >= 0:
                    for j in range(k):
                        out[w, i, flag_at + j] = 1.0 if valid[w, i, j] else 0.0
                if velocity_at >= 0:
                    for j in range(k):
                        g = (1.0 if valid[w, i, j] else 0.0) * speed_scale
                        n = index[w, i, j]
                        out[w, i, velocity_at + 2 * j] = (own_state[w, n, 4] - own_state[w, i, 4]) * g
                        out[w, i, velocity_at + 2 * j + 1] = (own_state[w, n, 5] - own_state[w, i, 5]) * g
            for j in range(m):
                d = cd[w, i, j]
                factor = 1.0 / (d if d >= cattle_range or d != d else cattle_range)
                out[w, i, cattle_at + 2 * j] = cdx[w, i, j] * factor
                out[w, i, cattle_at + 2 * j + 1] = cdy[w, i, j] * factor
            if goal_at >= 0:
                gx, gy = goal_dxy[w, i, 0], goal_dxy[w, i, 1]
                d = np.sqrt(gx * gx + gy * gy)
                factor = 1.0 / (d if d >= cattle_range or d != d else cattle_range)
                out[w, i, goal_at] = gx * factor
                out[w, i, goal_at + 1] = gy * factor
            if buffer_at >= 0:
                for b in range(steps):
                    out[w, i, buffer_at + 2 * b] = action_buffer[w, i, b, 0]
                    out[w, i, buffer_at + 2 * b + 1] = action_buffer[w, i, b, 1]
            if active_at >= 0:
                out[w, i, active_at] = 1.0
