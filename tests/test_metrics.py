"""Metrics on hand-made scenes: the winding-number effectiveness and the batched helpers."""

from __future__ import annotations

import numpy as np
import pytest

from herdctl import metrics

SQUARE = np.array([[0.0, 0.0], [4.0, 0.0], [4.0, 4.0], [0.0, 4.0]])


def test_convex_square() -> None:
    cows = np.array([[2.0, 2.0], [1.0, 3.0], [5.0, 2.0], [-1.0, -1.0]])
    assert metrics.effectiveness(SQUARE, cows) == 50.0


def test_concave_placement_leaves_the_notch_outside() -> None:
    # A pentagon with a notch pushed up from the bottom edge at (2, 1).
    drones = np.array([[0.0, 0.0], [4.0, 0.0], [4.0, 4.0], [2.0, 1.0], [0.0, 4.0]])
    inside, notch, below_edge = [2.0, 3.0], [2.0, 0.5], [1.0, 0.25]
    cows = np.array([inside, notch, below_edge])
    np.testing.assert_array_equal(metrics.enclosed(drones, cows)[0], [True, False, False])


def test_index_order_that_would_self_intersect_is_reordered() -> None:
    bowtie = SQUARE[[0, 2, 1, 3]]  # in index order the edges cross at the centre
    cows = np.array([[2.0, 1.0], [2.0, 3.0], [1.0, 2.0], [3.0, 2.0]])
    assert metrics.effectiveness(bowtie, cows) == 100.0
    assert metrics.effectiveness(bowtie, cows) == metrics.effectiveness(SQUARE, cows)


def test_cows_on_edges_and_vertices_count_as_inside() -> None:
    cows = np.array([[2.0, 0.0], [4.0, 2.0], [0.0, 0.0], [2.0, 4.0], [2.0, 4.000001]])
    np.testing.assert_array_equal(metrics.enclosed(SQUARE, cows)[0], [True, True, True, True, False])


def test_exactly_three_drones_and_fewer() -> None:
    triangle = np.array([[0.0, 0.0], [4.0, 0.0], [0.0, 4.0]])
    cows = np.array([[1.0, 1.0], [3.0, 3.0]])
    assert metrics.effectiveness(triangle, cows) == 50.0
    assert metrics.effectiveness(triangle[:2], cows) == 0.0
    assert metrics.effectiveness(triangle[:2], np.array([[2.0, 0.0]])) == 0.0  # even on the segment


def test_collinear_drones_enclose_only_what_lies_on_their_line() -> None:
    line = np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0], [3.0, 0.0]])
    assert metrics.effectiveness(line, np.array([[1.5, 0.5], [1.5, -0.5]])) == 0.0
    assert metrics.effectiveness(line, np.array([[1.5, 0.0]])) == 100.0


def test_batch_with_mask_matches_single_worlds() -> None:
    rng = np.random.default_rng(0)
    drones = rng.uniform(-3, 3, size=(6, 8, 2))
    cows = rng.uniform(-2, 2, size=(6, 16, 2))
    mask = np.arange(8)[None] < rng.integers(3, 9, size=6)[:, None]
    batch = metrics.effectiveness(drones, cows, mask)
    single = [metrics.effectiveness(drones[w][mask[w]], cows[w]) for w in range(6)]
    np.testing.assert_allclose(batch, single)
    # Inactive slots are ignored wherever they sit.
    moved = drones.copy()
    moved[~mask] = 100.0
    np.testing.assert_allclose(metrics.effectiveness(moved, cows, mask), batch)


def test_centroid_distance_range_and_evenness() -> None:
    cows = np.array([[10.0, 0.0], [12.0, 0.0]])
    assert metrics.centroid_distance(SQUARE, cows) == pytest.approx(np.hypot(9.0, 2.0))
    assert metrics.distribution_range(SQUARE) == pytest.approx(np.hypot(2.0, 2.0))
    assert metrics.distribution_range(cows) == pytest.approx(1.0)
    # Drones equally far from their two nearest cows: evenness 0; one drone farther: positive.
    ring = np.array([[0.0, 1.0], [0.0, -1.0]])
    pair = np.array([[-0.5, 0.0], [0.5, 0.0]])
    assert metrics.drone_evenness(ring, pair) == pytest.approx(0.0)
    uneven = np.array([[0.0, 1.0], [0.0, -3.0]])
    far = np.hypot(0.5, 3.0)
    near = np.hypot(0.5, 1.0)
    assert metrics.drone_evenness(uneven, pair) == pytest.approx(((far - near) / 2) ** 2)


def test_min_distance_collision_and_mask() -> None:
    drones = np.array([[[0.0, 0.0], [0.15, 0.0], [3.0, 0.0]]])
    assert metrics.min_drone_distance(drones)[0] == pytest.approx(0.15)
    assert metrics.drone_collision(drones)[0]
    mask = np.array([[True, False, True]])
    assert metrics.min_drone_distance(drones, mask)[0] == pytest.approx(3.0)
    assert not metrics.drone_collision(drones, mask)[0]
    assert metrics.min_drone_distance(drones[0, :1]) == np.inf


def test_herd_fragmentation_counts_connected_groups() -> None:
    herd = np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0], [10.0, 10.0], [10.5, 10.0], [30.0, 0.0]])
    assert metrics.herd_fragmentation(herd, radius=1.2) == 3
    batch = np.stack([herd, herd * 0.05])  # shrunk, every cow within reach of another
    np.testing.assert_array_equal(metrics.herd_fragmentation(batch, radius=1.2), [3, 1])


def test_bad_shapes_are_rejected() -> None:
    with pytest.raises(ValueError, match=r"\(n, 2\) or \(W, n, 2\)"):
        metrics.effectiveness(np.zeros((4, 3)), np.zeros((2, 2)))


def _enclosed_numpy(drones: np.ndarray, cows: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """The NumPy construction of :func:`metrics.enclosed`'s polygon (angular_order, take_along_axis),
    then the winding loop: the reference of its compiled polygon."""
    order = metrics.angular_order(drones, mask)
    poly = np.ascontiguousarray(np.take_along_axis(drones, order[..., None], axis=1))
    out = np.empty(cows.shape[:2], dtype=bool)
    metrics._compiled_winding()(poly, mask.sum(1), np.ascontiguousarray(cows), metrics.EDGE_TOLERANCE, out)
    return out


@pytest.mark.parametrize("worlds,slots", [(1, 1), (1, 3), (1, 24), (4, 5), (7, 12)])
def test_compiled_polygon_is_angular_orders_bit_for_bit(worlds: int, slots: int) -> None:
    rng = np.random.default_rng(worlds * 100 + slots)
    _, polygon, _ = metrics._compiled_enclosure()
    for trial in range(40):
        drones = rng.normal(0.0, 3.0, (worlds, slots, 2))
        if slots > 2:
            drones[:, 1] = drones[:, 0]  # coincident drones: the same angle and radius
            drones[:, 2] = 2.0 * drones[:, 0]  # collinear: the same angle (about), a larger radius
        if trial % 4 == 0:
            drones = np.round(drones)  # grid points: exact ties of angles
        count = rng.integers(0, slots + 1, worlds)  # 0: no drone (NaN centroid), padded slots after
        mask = np.arange(slots)[None] < count[:, None]
        if trial % 5 == 0:
            mask = (
                rng.random((worlds, slots)) < 0.6
            )  # gaps anywhere: angular_order does not need slots in order
        cows = rng.normal(0.0, 3.0, (worlds, 50, 2))
        # The compiled polygon is the NumPy one, vertex for vertex.
        rel = metrics._compiled_enclosure()[0](drones, mask)
        with np.errstate(invalid="ignore", divide="ignore"):
            expected_rel = drones - metrics.centroid(drones, mask)[:, None, :]
        np.testing.assert_array_equal(rel, expected_rel)
        poly, vertices = polygon(
            drones, mask, np.arctan2(rel[..., 1], rel[..., 0]), np.hypot(rel[..., 0], rel[..., 1])
        )
        with np.errstate(invalid="ignore", divide="ignore"):
            order = metrics.angular_order(drones, mask)
        np.testing.assert_array_equal(poly, np.take_along_axis(drones, order[..., None], axis=1))
        np.testing.assert_array_equal(vertices, mask.sum(1))
        with np.errstate(invalid="ignore", divide="ignore"):
            expected = _enclosed_numpy(drones, cows, mask)
            np.testing.assert_array_equal(metrics.enclosed(drones, cows, mask), expected)
            np.testing.assert_array_equal(
                metrics.effectiveness(drones, cows, mask), 100.0 * expected.mean(-1)
            )
