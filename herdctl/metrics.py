"""Herding metrics, batched, pure functions (used by the environment, evaluation and report).

Every function takes one world ``(n, 2)`` or a batch ``(W, n, 2)`` of planar positions in metres, with an
optional bool mask ``(W, D)`` of the drones that fly, and returns a scalar or ``(W,)`` accordingly.
"""

from __future__ import annotations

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
    if xy.ndim == 2:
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
    drones, _ = _batch(drones_xy)
    cows, _ = _batch(cattle_xy)
    m = _mask(drone_mask, drones.shape[:2])
    worlds, slots = m.shape
    order = angular_order(drones, m)
    poly = np.take_along_axis(drones, order[..., None], axis=1)  # (W, D, 2), active first
    count = m.sum(1)  # (W,)
    k = np.arange(slots)[None, :]
    nxt = np.where(k + 1 < count[:, None], k + 1, 0)
    edge_valid = k < count[:, None]  # (W, D)
    a = poly[:, None, :, :]  # (W, 1, D, 2) edge start
    b = np.take_along_axis(poly, nxt[..., None], axis=1)[:, None, :, :]  # edge end
    p = cows[:, :, None, :]  # (W, n, 1, 2)
    ab = b - a
    ap = p - a
    cross = ab[..., 0] * ap[..., 1] - ab[..., 1] * ap[..., 0]  # > 0: p left of a->b
    ay, by, py = a[..., 1], b[..., 1], p[..., 1]
    valid = edge_valid[:, None, :]
    up = (ay <= py) & (by > py) & (cross > 0) & valid
    down = (ay > py) & (by <= py) & (cross < 0) & valid
    winding = up.sum(-1) - down.sum(-1)
    # A cow on an edge counts as inside. |cross| <= tol max(|ab|, 1) implies
    # |cross| <= tol (|ab_x| + |ab_y| + 1):
    # the cheap bound picks the few candidates, the exact test runs on those alone.
    abs_ab = np.abs(ab[..., 0]) + np.abs(ab[..., 1]) + 1.0
    candidate = (np.abs(cross) <= EDGE_TOLERANCE * abs_ab) & valid
    on_edge = np.zeros(winding.shape, dtype=bool)
    if candidate.any():
        w, c, e = np.nonzero(candidate)
        abw = ab[w, 0, e]
        apw = ap[w, c, e]
        length = np.hypot(abw[:, 0], abw[:, 1])
        dot = (apw * abw).sum(-1)
        hit = (
            (np.abs(cross[w, c, e]) <= EDGE_TOLERANCE * np.maximum(length, 1.0))
            & (dot >= -EDGE_TOLERANCE)
            & (dot <= length * length + EDGE_TOLERANCE)
        )
        on_edge[w[hit], c[hit]] = True
    inside = (winding != 0) | on_edge
    return inside & (count >= 3)[:, None]


def effectiveness(
    drones_xy: np.ndarray, cattle_xy: np.ndarray, drone_mask: np.ndarray | None = None
) -> np.ndarray | float:
    """Paper section 4.2: percentage of cows inside the drones' polygon by the winding number.

    Drones are taken in angular order around their centroid; a cow on an edge counts as inside; fewer
    than 3 active drones score 0. Returns a float for one world, ``(W,)`` for a batch.
    """
    _, single = _batch(drones_xy)
    inside = enclosed(drones_xy, cattle_xy, drone_mask)
    return _unbatch(100.0 * inside.mean(-1), single)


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
