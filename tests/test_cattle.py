"""Olfati-Saber flocking: lattice, consensus, energy, drone repulsion, speed cap, degenerate inputs."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from herdctl.config.cattle import CattleConfig
from herdctl.world.cattle import FlockingModel, bump, integrate, sigma_norm

DT = 1.0 / 60.0


def grid_herd(seed: int = 1, spacing: float = 0.95) -> tuple[np.ndarray, np.ndarray]:
    """A connected 4x4 herd with jitter and random velocities, ``(1, 16, 2)`` each."""
    rng = np.random.default_rng(seed)
    grid = np.stack(np.meshgrid(np.arange(4), np.arange(4)), -1).reshape(-1, 2) * spacing
    pos = (grid + rng.uniform(-0.1, 0.1, grid.shape))[None]
    vel = rng.uniform(-0.1, 0.1, pos.shape)
    return pos, vel


def hamiltonian(model: FlockingModel, pos: np.ndarray, vel: np.ndarray) -> float:
    """Olfati-Saber's energy: c1a * pair potentials + kinetic energy (unit masses)."""
    d = pos[0][:, None] - pos[0][None]
    iu = np.triu_indices(pos.shape[1], 1)
    potential = model.potential((d * d).sum(-1)[iu]).sum()
    return model.config.gradient_gain * potential + 0.5 * float((vel * vel).sum())


def pair_distances(pos: np.ndarray) -> np.ndarray:
    d = pos[0][:, None] - pos[0][None]
    dist = np.sqrt((d * d).sum(-1))
    np.fill_diagonal(dist, np.inf)
    return dist


def test_sigma_norm_and_bump_follow_their_definitions() -> None:
    assert sigma_norm(0.0, 0.1) == 0.0
    assert sigma_norm(4.0, 0.1) == pytest.approx((np.sqrt(1.4) - 1) / 0.1)
    x = np.array([0.0, 0.1, 0.2, 0.6, 1.0, 1.5])
    np.testing.assert_allclose(bump(x, 0.2), [1, 1, 1, 0.5, 0, 0], atol=1e-12)


def test_free_herd_settles_into_a_lattice_with_consensus_and_no_energy_growth() -> None:
    model = FlockingModel.from_config(CattleConfig())
    pos, vel = grid_herd()
    energies = []
    for step in range(3600):  # 60 s
        if step % 60 == 0:
            energies.append(hamiltonian(model, pos, vel))
        pos, vel = integrate(pos, vel, model.acceleration(pos, vel), DT, 0.2)
    energies = np.array(energies)
    d = model.config.lattice_distance
    dist = pair_distances(pos)
    neighbours = dist[dist < model.config.interaction_range]
    assert neighbours.size >= 16
    np.testing.assert_allclose(neighbours, d, rtol=0.02)
    assert np.abs(vel[0] - vel[0].mean(0)).max() < 1e-3
    assert energies[-1] < energies[0]
    assert np.diff(energies).max() <= 1e-6 * energies[0]


def test_cows_flee_a_nearby_drone() -> None:
    model = FlockingModel.from_config(CattleConfig())
    pos, _ = grid_herd()
    vel = np.zeros_like(pos)
    edge_cow = int(np.argmin(pos[0, :, 0]))
    drone = pos[:, edge_cow : edge_cow + 1].copy() - np.array([0.5, 0.0])  # 0.5 m to its -x side
    mask = np.ones((1, 1), dtype=bool)
    start = np.linalg.norm(pos[0, edge_cow] - drone[0, 0])
    for _ in range(60):
        pos, vel = integrate(pos, vel, model.acceleration(pos, vel, drone, mask), DT, 0.2)
    assert np.linalg.norm(pos[0, edge_cow] - drone[0, 0]) > start + 0.1
    assert vel[0, edge_cow, 0] > 0.1  # moving away, along +x


def test_inactive_drones_do_not_push() -> None:
    model = FlockingModel.from_config(CattleConfig())
    pos, vel = grid_herd()
    drone = pos[:, :1] + 0.3
    pushed = model.drone_repulsion(pos, drone, np.ones((1, 1), dtype=bool))
    ignored = model.drone_repulsion(pos, drone, np.zeros((1, 1), dtype=bool))
    assert np.abs(pushed).max() > 0
    assert np.abs(ignored).max() == 0


def test_no_cow_exceeds_its_top_speed() -> None:
    model = FlockingModel.from_config(CattleConfig(max_speed=0.2))
    pos, vel = grid_herd()
    drones = pos[:, :4].copy() + 0.05  # drones right on top of four cows push hard
    mask = np.ones((1, 4), dtype=bool)
    for _ in range(120):
        pos, vel = integrate(pos, vel, model.acceleration(pos, vel, drones, mask), DT, 0.2)
        assert np.sqrt((vel * vel).sum(-1)).max() <= 0.2 + 1e-12


@pytest.mark.parametrize("dense_max_cows", [64, 1])
def test_degenerate_inputs_stay_finite(dense_max_cows: int) -> None:
    model = FlockingModel.from_config(CattleConfig(dense_max_cows=dense_max_cows))
    pos, vel = grid_herd()
    pos[0, 1] = pos[0, 0]  # two cows coincide
    drones = pos[:, 2:3].copy()  # a drone exactly on a cow
    acc = model.acceleration(pos, vel, drones, np.ones((1, 1), dtype=bool))
    assert np.isfinite(acc).all()
    # The coincident pair is pushed apart, in opposite directions.
    assert acc[0, 0, 0] < 0 < acc[0, 1, 0]
    for _ in range(60):
        pos, vel = integrate(pos, vel, model.acceleration(pos, vel, drones, np.ones((1, 1), bool)), DT, 0.2)
    assert np.isfinite(pos).all()
    assert np.linalg.norm(pos[0, 0] - pos[0, 1]) > 0.05


def test_grid_path_gives_the_dense_path_bits() -> None:
    rng = np.random.default_rng(7)
    pos = rng.uniform(-3, 3, size=(3, 40, 2))
    vel = rng.uniform(-0.2, 0.2, size=pos.shape)
    drones = rng.uniform(-3, 3, size=(3, 5, 2))
    mask = rng.random((3, 5)) < 0.7
    dense = FlockingModel.from_config(CattleConfig(count=40))
    sparse = FlockingModel.from_config(dataclasses.replace(CattleConfig(count=40), dense_max_cows=10))
    i_d, j_d = dense.neighbour_pairs(pos)
    i_s, j_s = sparse.neighbour_pairs(pos)
    assert i_d.size > 50
    # The same pairs in the same order (world, i, j), so the lattice's sums and the herd the same bits.
    np.testing.assert_array_equal(i_d, i_s)
    np.testing.assert_array_equal(j_d, j_s)
    np.testing.assert_array_equal(
        dense.acceleration(pos, vel, drones, mask), sparse.acceleration(pos, vel, drones, mask)
    )


@pytest.mark.parametrize(
    "layout", ["uniform", "clustered", "spread", "on_cell_edges", "coincident", "one_not_finite"]
)
def test_grid_finds_the_every_pair_test_pairs_in_its_order(layout: str) -> None:
    from herdctl.world.step_kernel import grid_pairs, near_pairs

    rng = np.random.default_rng(11)
    pos = rng.uniform(-6, 6, size=(3, 150, 2))
    if layout == "clustered":
        pos *= 0.1  # every cow within range of most others: one cell
    elif layout == "spread":
        pos[:, :5] *= 1e4  # a few strays far out: the cells widen, the grid stays about n cells
    elif layout == "on_cell_edges":
        pos = np.round(pos / 1.2) * 1.2 + rng.choice([0.0, 1.2 - 1e-12, 1e-12], size=pos.shape)
    elif layout == "coincident":
        pos[:, 1::2] = pos[:, ::2]
    elif layout == "one_not_finite":
        pos[1, 7, 0] = np.inf  # that world is tested pair by pair, the others through the grid
    every = near_pairs(pos, 1.2**2)
    grid = grid_pairs(pos, 1.2**2, 1.2 * (1 + 1e-9))
    assert every[0].size > 0
    np.testing.assert_array_equal(every[0], grid[0])
    np.testing.assert_array_equal(every[1], grid[1])


def test_neighbour_pairs_are_exactly_those_within_range() -> None:
    rng = np.random.default_rng(3)
    pos = rng.uniform(-5, 5, size=(2, 200, 2))
    model = FlockingModel.from_config(CattleConfig(count=200))
    i, j = model.neighbour_pairs(pos)
    flat = pos.reshape(-1, 2)
    found = set(zip(i.tolist(), j.tolist(), strict=True))
    expected = set()
    for w in range(2):
        d = pos[w][:, None] - pos[w][None]
        close = np.argwhere(np.triu((d * d).sum(-1) < 1.2**2, 1))
        expected |= {(w * 200 + a, w * 200 + b) for a, b in close}
    assert found == expected
    assert len(found) < 0.1 * 2 * 200 * 199 / 2  # sparse: far fewer than all pairs
    assert np.all(np.linalg.norm(flat[i] - flat[j], axis=1) < 1.2)


def test_group_objective_draws_the_herd_to_its_target() -> None:
    go = dataclasses.replace(CattleConfig().group_objective, enabled=True, target=(5.0, 0.0))
    model = FlockingModel.from_config(dataclasses.replace(CattleConfig(), group_objective=go))
    pos, vel = grid_herd()
    start = np.linalg.norm(pos[0].mean(0) - [5.0, 0.0])
    for _ in range(600):
        pos, vel = integrate(pos, vel, model.acceleration(pos, vel), DT, 0.2)
    assert np.linalg.norm(pos[0].mean(0) - [5.0, 0.0]) < start - 1.0
