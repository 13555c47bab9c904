"""Herding metrics, batched, pure functions (used by the environment, evaluation and report).

Every function takes one world ``(n, 2)`` or a batch ``(W, n, 2)`` of planar positions in metres, with an
optional bool mask ``(W, D)`` of the drones that fly, and returns a scalar or ``(W,)`` accordingly.
"""

from __future__ import annotations

import functools
import math

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

# Tolerance (m) within which a cow counts as lying on a polygon edge (and so inside).
EDGE_TOLERANCE = 1e-9
# Two drones closer than this, centre to centre, collide and the episode ends. The paper scores such
# episodes 0 (section 5) without giving the distance; it is the authors' code's COLLISION_THRESHOLD
# (gym_pybullet_drones/sb3_envs/CattleAviary.py). Spelled here only: termination.collision_distance
# defaults to it, and the pybullet backend's contact check and drone_collision use it.
COLLISION_DISTANCE = 0.2  # m


def _batch(xy: np.ndarray) -> tuple[np.ndarray, bool]:
    xy = np.asarray(xy, dtype=float)
    if xy.ndim == 2 and xy.shape[-1] == 2:
        return xy[None], True
    if xy.ndim != 3 or xy.shape[-1] != 2:
        raise ValueError(f"expected positions of shape (n, 2) or (W, n, 2), got {xy.shape}")
    return xy, False


def _mask(mask: np.ndarray | None, shape: tuple[int, int]) -> np.ndarray:
    if mask is None:
        return np.ones(shape, dtype=bool)
    m = np.asarray(mask, dtype=bool)
    return m[None] if m.ndim == 1 else m


def _unbatch(value: np.ndarray, single: bool) -> np.ndarray | float:
    return value[0].item() if single else value


def centroid(xy: np.ndarray, mask: np.ndarray | None = None) -> np.ndarray:
    """Mean position of the (masked) agents, ``(2,)`` or ``(W, 2)``; NaN where no agent is active."""
    pts, single = _batch(xy)
    m = _mask(mask, pts.shape[:2])
    count = m.sum(1, keepdims=True)
    with np.errstate(invalid="ignore", divide="ignore"):
        c = (pts * m[..., None]).sum(1) / count
    return c[0] if single else c


def angular_order(drones_xy: np.ndarray, drone_mask: np.ndarray | None = None) -> np.ndarray:
    """Indices ``(W, D)`` that sort each world's active drones by angle around their centroid (ties by
    distance), inactive slots last. Taken in this order the drones form a polygon that never
    self-intersects (it is star-shaped from the centroid), whatever order their slots are in."""
    pts, _ = _batch(drones_xy)
    m = _mask(drone_mask, pts.shape[:2])
    c = centroid(pts, m)
    rel = pts - c[:, None, :]
    angle = np.where(m, np.arctan2(rel[..., 1], rel[..., 0]), np.inf)
    radius = np.where(m, np.hypot(rel[..., 0], rel[..., 1]), np.inf)
    return np.lexsort((radius, angle), axis=-1)


def enclosed(
    drones_xy: np.ndarray, cattle_xy: np.ndarray, drone_mask: np.ndarray | None = None
) -> np.ndarray:
    """``(W, n)`` bool: which cows lie inside the drones' polygon (winding number != 0, or on an edge).

    The polygon joins the active drones in angular order around their centroid; with fewer than 3 active
    drones nothing is enclosed.
    """
    return _enclosure(drones_xy, cattle_xy, drone_mask)[0]


def _enclosure(
    drones_xy: np.ndarray, cattle_xy: np.ndarray, drone_mask: np.ndarray | None
) -> tuple[np.ndarray, np.ndarray]:
    """:func:`enclosed` ``(W, n)`` and the number of enclosed cows per world ``(W,)`` int64.

    The polygon is :func:`angular_order`'s, built by two compiled loops (:func:`_offsets`,
    :func:`_polygon`) around NumPy's ``arctan2`` and ``hypot`` of the same strided views as there, so
    that the angles keep their bits (NumPy's SIMD versions differ from the C library's in the last bit).
    """
    drones, _ = _batch(drones_xy)
    cows, _ = _batch(cattle_xy)
    m = np.ascontiguousarray(_mask(drone_mask, drones.shape[:2]))
    drones = np.ascontiguousarray(drones)
    offsets, polygon, winding = _compiled_enclosure()
    rel = offsets(drones, m)  # (W, D, 2), as angular_order's
    poly, count = polygon(drones, m, np.arctan2(rel[..., 1], rel[..., 0]), np.hypot(rel[..., 0], rel[..., 1]))
    out = np.empty(cows.shape[:2], dtype=bool)
    winding(poly, count, np.ascontiguousarray(cows), EDGE_TOLERANCE, out)
    return out, np.add.reduce(out, axis=-1)


def _offsets(drones, mask):  # type: ignore[no-untyped-def]
    """``(W, D, 2)`` each drone's position ``drones (W, D, 2)`` relative to the centroid of its world's
    flying drones ``mask (W, D)`` (NaN without one): :func:`centroid`'s sums, from +0.0 in slot order as
    NumPy's sum over that axis adds, then its division."""
    worlds, slots, _ = drones.shape
    rel = np.empty((worlds, slots, 2))
    for w in range(worlds):
        sx = 0.0
        sy = 0.0
        count = 0
        for d in range(slots):
            f = 1.0 if mask[w, d] else 0.0
            sx += drones[w, d, 0] * f
            sy += drones[w, d, 1] * f
            count += 1 if mask[w, d] else 0
        cx = sx / count
        cy = sy / count
        for d in range(slots):
            rel[w, d, 0] = drones[w, d, 0] - cx
            rel[w, d, 1] = drones[w, d, 1] - cy
    return rel


def _polygon(drones, mask, angle, radius):  # type: ignore[no-untyped-def]
    """The polygon ``(W, D, 2)`` of :func:`enclosed` (the drones taken in :func:`angular_order`: by angle,
    then radius, then slot, the padded slots last) and its vertex counts ``(W,)``, from the angles and
    radii ``(W, D)`` of the drones around their centroid. A stable insertion sort: a handful of drones."""
    worlds, slots, _ = drones.shape
    poly = np.empty((worlds, slots, 2))
    count = np.zeros(worlds, dtype=np.int64)
    order = np.empty(slots, dtype=np.int64)
    keys = np.empty(slots)
    ties = np.empty(slots)
    for w in range(worlds):
        for d in range(slots):
            flying = mask[w, d]
            count[w] += 1 if flying else 0
            a = angle[w, d] if flying else np.inf
            r = radius[w, d] if flying else np.inf
            t = d
            while t > 0:  # NumPy's order of floats: NaN last
                ka, kr = keys[t - 1], ties[t - 1]
                a_first = a < ka or (ka != ka and a == a)
                k_first = ka < a or (a != a and ka == ka)
                r_first = r < kr or (kr != kr and r == r)
                if not (a_first or (not k_first and r_first)):
                    break
                keys[t] = keys[t - 1]
                ties[t] = ties[t - 1]
                order[t] = order[t - 1]
                t -= 1
            keys[t] = a
            ties[t] = r
            order[t] = d
        for k in range(slots):
            poly[w, k, 0] = drones[w, order[k], 0]
            poly[w, k, 1] = drones[w, order[k], 1]
    return poly, count


def _winding(poly, count, cows, tol, out):  # type: ignore[no-untyped-def]
    """The loop of :func:`enclosed`, compiled by :func:`_compiled_winding`: ``out (W, n)`` True for the cows
    ``(W, n, 2)`` inside the polygon of each world's first ``count (W,)`` vertices ``poly (W, D, 2)`` (in
    angular order) by the winding number (Sunday's crossing rule), or on one of its edges within ``tol``.

    A cow on an edge counts as inside: ``|cross| <= tol max(|ab|, 1)`` with the foot of the cow on the edge
    between its ends (``-tol <= ap . ab <= |ab|^2 + tol``). ``|cross| <= tol (|ab_x| + |ab_y| + 1)`` (which
    it implies) screens the edges first, so that the exact test runs on the few candidates.
    """
    worlds, n, _ = cows.shape
    for w in range(worlds):
        m = count[w]
        for c in range(n):
            px, py = cows[w, c, 0], cows[w, c, 1]
            winding = 0
            on_edge = False
            for e in range(m if m >= 3 else 0):
                f = e + 1 if e + 1 < m else 0
                ax, ay = poly[w, e, 0], poly[w, e, 1]
                abx, aby = poly[w, f, 0] - ax, poly[w, f, 1] - ay
                apx, apy = px - ax, py - ay
                cross = abx * apy - aby * apx  # > 0: the cow left of a -> b
                by = poly[w, f, 1]
                if ay <= py and by > py and cross > 0:
                    winding += 1
                elif ay > py and by <= py and cross < 0:
                    winding -= 1
                if abs(cross) <= tol * (abs(abx) + abs(aby) + 1.0):
                    length = math.hypot(abx, aby)
                    dot = apx * abx + apy * aby
                    if abs(cross) <= tol * max(length, 1.0) and dot >= -tol and dot <= length * length + tol:
                        on_edge = True
            out[w, c] = m >= 3 and (winding != 0 or on_edge)


@functools.cache
def _compiled_winding():  # type: ignore[no-untyped-def]
    """:func:`_winding` compiled by numba, on first use (importing numba takes about 0.8 s, which commands
    that score no episode should not pay) and cached on disk as the shield's loop
    (:func:`herdctl.jit.compiled`)."""
    from herdctl.jit import compiled

    return compiled(_winding)


@functools.cache
def _compiled_enclosure():  # type: ignore[no-untyped-def]
    """:func:`_offsets`, :func:`_polygon` and :func:`_winding`, compiled on first use as
    :func:`_compiled_winding` is."""
    from herdctl.jit import compiled

    return compiled(_offsets), compiled(_polygon), _compiled_winding()


def effectiveness(
    drones_xy: np.ndarray, cattle_xy: np.ndarray, drone_mask: np.ndarray | None = None
) -> np.ndarray | float:
    """Paper section 4.2: percentage of cows inside the drones' polygon by the winding number.

    Drones are taken in angular order around their centroid; a cow on an edge counts as inside; fewer
    than 3 active drones score 0. Returns a float for one world, ``(W,)`` for a batch.
    """
    _, single = _batch(drones_xy)
    inside, count = _enclosure(drones_xy, cattle_xy, drone_mask)
    # count / n is inside.mean(-1) to the bit (an exact integer over n), without np.mean's Python layers.
    return _unbatch(100.0 * (count / inside.shape[-1]), single)


def centroid_distance(
    drones_xy: np.ndarray, cattle_xy: np.ndarray, drone_mask: np.ndarray | None = None
) -> np.ndarray | float:
    """Distance between the drones' centroid and the herd's centroid, m."""
    _, single = _batch(drones_xy)
    d = centroid(drones_xy, drone_mask) - centroid(cattle_xy)
    d = np.atleast_2d(d)
    return _unbatch(np.hypot(d[:, 0], d[:, 1]), single)


def distribution_range(xy: np.ndarray, mask: np.ndarray | None = None) -> np.ndarray | float:
    """Largest distance of an (active) agent from its group's centroid, m (0 for an empty group)."""
    pts, single = _batch(xy)
    m = _mask(mask, pts.shape[:2])
    rel = pts - centroid(pts, m)[:, None, :]
    r = np.where(m, np.hypot(rel[..., 0], rel[..., 1]), -np.inf).max(1)
    return _unbatch(np.where(np.isfinite(r), r, 0.0), single)


def drone_evenness(
    drones_xy: np.ndarray, cattle_xy: np.ndarray, drone_mask: np.ndarray | None = None, nearest: int = 2
) -> np.ndarray | float:
    """Variance over active drones of each drone's mean distance to its ``nearest`` cows, m^2."""
    drones, single = _batch(drones_xy)
    cows, _ = _batch(cattle_xy)
    m = _mask(drone_mask, drones.shape[:2])
    k = min(nearest, cows.shape[1])
    diff = drones[:, :, None, :] - cows[:, None, :, :]
    dist = np.hypot(diff[..., 0], diff[..., 1])  # (W, D, n)
    near = np.partition(dist, k - 1, axis=-1)[..., :k].mean(-1)  # (W, D)
    count = m.sum(1)
    mean = (near * m).sum(1) / np.maximum(count, 1)
    var = (((near - mean[:, None]) ** 2) * m).sum(1) / np.maximum(count, 1)
    return _unbatch(var, single)


def min_drone_distance(drones_xy: np.ndarray, drone_mask: np.ndarray | None = None) -> np.ndarray | float:
    """Smallest distance between two active drones, m (inf with fewer than two)."""
    drones, single = _batch(drones_xy)
    m = _mask(drone_mask, drones.shape[:2])
    diff = drones[:, :, None, :] - drones[:, None, :, :]
    dist = np.hypot(diff[..., 0], diff[..., 1])
    pair = m[:, :, None] & m[:, None, :]
    pair &= ~np.eye(m.shape[1], dtype=bool)[None]
    return _unbatch(np.where(pair, dist, np.inf).min(axis=(1, 2)), single)


def drone_collision(
    drones_xy: np.ndarray, drone_mask: np.ndarray | None = None, distance: float = COLLISION_DISTANCE
) -> np.ndarray | bool:
    """Whether two active drones are closer than ``distance`` (m; default :data:`COLLISION_DISTANCE`)."""
    d = min_drone_distance(drones_xy, drone_mask)
    return bool(d < distance) if np.isscalar(d) else d < distance


def _cow_groups(cows: np.ndarray, radius: float) -> tuple[int, np.ndarray]:
    """Connected groups of cows ``(W, n, 2)`` (two joined when closer than ``radius``, m): their number over
    the batch and each cow's group label, flat ``(W * n,)``; a group never spans two worlds."""
    worlds, n, _ = cows.shape
    flat = cows.reshape(-1, 2)
    # Worlds are shifted apart so that one tree and one component labelling serve the whole batch.
    stride = 4.0 * float(np.abs(flat).max(initial=0.0)) + 10.0 * radius + 1.0
    shifted = flat.copy()
    shifted[:, 0] += np.repeat(np.arange(worlds) * stride, n)
    pairs = cKDTree(shifted).query_pairs(radius, output_type="ndarray")
    graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(worlds * n, worlds * n))
    return connected_components(graph, directed=False)


def herd_fragmentation(cattle_xy: np.ndarray, radius: float = 1.2) -> np.ndarray | int:
    """Number of connected groups of cows, two cows joined when closer than ``radius`` (m; default the
    alpha interaction range). 1 is a whole herd."""
    cows, single = _batch(cattle_xy)
    worlds, n, _ = cows.shape
    n_groups, labels = _cow_groups(cows, radius)
    # A group never spans two worlds, so counting groups per world is counting their worlds.
    group_world = np.empty(n_groups, dtype=np.int64)
    group_world[labels] = np.repeat(np.arange(worlds), n)
    groups = np.bincount(group_world, minlength=worlds)
    return int(groups[0]) if single else groups


def inside_goal(cattle_xy: np.ndarray, goal_centre: np.ndarray, radius: float) -> np.ndarray:
    """``(W, n)`` bool: each cow inside its world's circular goal paddock (task=drive; issue 16).

    :param cattle_xy: ``(W, n, 2)`` m.
    :param goal_centre: ``(W, 2)`` m.
    :param radius: the paddock's radius, m (a cow on the boundary is in).
    """
    rel = cattle_xy - np.asarray(goal_centre)[:, None, :]
    return (rel * rel).sum(-1) <= radius * radius


def goal_fraction(cattle_xy: np.ndarray, goal_centre: np.ndarray, radius: float) -> np.ndarray:
    """``(W,)`` the share of each world's herd inside its goal paddock, in [0, 1] (:func:`inside_goal`)."""
    return inside_goal(cattle_xy, goal_centre, radius).mean(-1)


def stray_cows(cattle_xy: np.ndarray, radius: float = 1.2, inside: np.ndarray | None = None) -> np.ndarray:
    """``(W,)`` cows lost to the herd: outside the largest connected group of cows (two cows joined when
    closer than ``radius``, m, as :func:`herd_fragmentation`) and, where ``inside`` ``(W, n)`` bool is given,
    outside the goal paddock too (a cow already penned is not lost, whichever group it is in)."""
    cows, _ = _batch(cattle_xy)
    worlds, n, _ = cows.shape
    n_groups, labels = _cow_groups(cows, radius)
    sizes = np.bincount(labels, minlength=n_groups)
    per_world = labels.reshape(worlds, n)
    # The largest group of each world (groups never span worlds): its label is the world's most common one.
    largest = np.take_along_axis(per_world, sizes[per_world].argmax(-1)[:, None], axis=1)
    stray = per_world != largest
    if inside is not None:
        stray &= ~np.asarray(inside, dtype=bool).reshape(worlds, n)
    return stray.sum(-1)
