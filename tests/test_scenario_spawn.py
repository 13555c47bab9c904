"""The cattle and drone spawn (``_place``): the same points as the one-batch-at-a-time placement it
replaced, bit for bit, and fast enough for herds of any size."""

from __future__ import annotations

import hashlib

import numpy as np
import pytest
from scipy.spatial import cKDTree

from herdctl.world.scenario import (
    _place,
    _place_blocks,
    _place_one_batch_at_a_time,
    _SpawnGrid,
    spawn_half_width,
)

# sha256 of the points and of the generator's next 4 draws (so the stream is left where it was), as the
# one-batch loop of revision 43b66e6 made them: the paper's 16 cows, the default 12 drone slots, and two
# herds big enough for the blocked placement.
GOLDEN = {
    (16, 2.0, 0.8): "5837c086b74dc6387405",
    (12, 1.5, 0.5): "c8491c2c7f3b77fb941f",
    (200, 2.0, 0.8): "314565827eb6b9fd36d6",
    (2000, 2.0, 0.8): "d042ff64a276c1daa99c",
}


@pytest.mark.parametrize(("count", "half", "sep"), list(GOLDEN))
def test_the_spawn_is_the_one_the_one_batch_loop_made(count: int, half: float, sep: float) -> None:
    rng = np.random.default_rng(7)
    points = _place(rng, count, spawn_half_width(half, count, sep), sep)
    digest = hashlib.sha256(points.tobytes() + rng.random(4).tobytes()).hexdigest()[:20]
    assert digest == GOLDEN[(count, half, sep)]


@pytest.mark.parametrize("seed", range(4))
def test_blocks_decide_as_one_batch_at_a_time(seed: int) -> None:
    """Both placements on the same draws: the same points and the same generator state after, including
    herds near jamming (small squares, where restarts happen)."""
    draw = np.random.default_rng(100 + seed)
    count = int(draw.integers(2, 120))
    sep = float(draw.uniform(0.3, 1.0))
    half = spawn_half_width(float(draw.uniform(0.5, 3.0)), count, sep)
    a, b = np.random.default_rng(seed), np.random.default_rng(seed)
    one = _place_one_batch_at_a_time(a, count, half, sep * sep)
    blocks = _place_blocks(b, count, half, sep * sep, _SpawnGrid(half, sep, count))
    assert (one is None) == (blocks is None)
    if one is not None:
        assert np.array_equal(one, blocks)
    assert a.bit_generator.state == b.bit_generator.state


def test_a_big_herd_keeps_its_separation_inside_its_square() -> None:
    count, sep = 5000, 0.8
    half = spawn_half_width(2.0, count, sep)
    points = _place(np.random.default_rng(0), count, half, sep)
    assert points.shape == (count, 2) and np.abs(points).max() <= half
    nearest, _ = cKDTree(points).query(points, k=2)
    assert nearest[:, 1].min() >= sep


def _spawn_gaps(cows: int, drones: int, *overrides: str):
    from herdctl.config.hydra import compose
    from herdctl.env.config import env_config
    from herdctl.world.scenario import sample_scenarios

    world = env_config(compose([f"env.cattle.count={cows}", "drones.max=24", *overrides])).world
    scenario = sample_scenarios(world, 1000, np.arange(1_000_000, 1_000_012), drones)
    d = scenario.cattle_xy[:, :, None, :] - scenario.drone_xy[:, None, :drones, :]
    return scenario, np.sqrt((d * d).sum(-1)).min(axis=(1, 2))


def test_a_big_herd_spawns_clear_of_the_drones() -> None:
    """200 cows grow the herd's square into the drones' spawn: without the clearance a cow starts 0.3 m
    from a drone (an unsafe state before any controller acts); with it every herd starts 1 m clear, moved
    straight out with its centre, its shape kept."""
    crowded, near = _spawn_gaps(200, 24, "env.scenario.spawn_clearance=0")
    cleared, gap = _spawn_gaps(200, 24)
    assert near.min() < 0.5  # the problem is real, so this test can fail
    assert gap.min() >= 1.0
    moved = np.flatnonzero(near < 1.0)
    assert moved.size and (gap[near >= 1.0] == near[near >= 1.0]).all()  # clear herds are left alone
    shift = cleared.cattle_xy - crowded.cattle_xy
    np.testing.assert_allclose(shift, np.broadcast_to(shift[:, :1, :], shift.shape), atol=1e-12)  # rigid
    np.testing.assert_allclose(cleared.herd_centre - crowded.herd_centre, shift[:, 0, :], atol=1e-12)
    assert (np.hypot(*shift[moved, 0, :].T) <= 6.0).all()  # moved out by what it needs, not far away


def test_the_papers_herd_never_needs_the_clearance() -> None:
    a, _ = _spawn_gaps(16, 12)
    b, _ = _spawn_gaps(16, 12, "env.scenario.spawn_clearance=0")
    np.testing.assert_array_equal(a.cattle_xy, b.cattle_xy)
    np.testing.assert_array_equal(a.herd_centre, b.herd_centre)


def test_the_paper_preset_and_older_runs_keep_the_authors_spawn() -> None:
    """+experiment=paper spawns as the authors' code (herds may start within 1 m of the grid's drones), and a
    config saved before env.scenario.spawn_clearance reads it as 0, the spawn it ran on."""
    from omegaconf import OmegaConf

    from herdctl.config.hydra import compose
    from herdctl.config.schema import world_config

    paper = compose(["+experiment=paper"])
    assert world_config(paper).env.scenario.spawn_clearance == 0.0
    saved = OmegaConf.to_container(compose([]))
    assert world_config(saved).env.scenario.spawn_clearance == 1.0
    del saved["env"]["scenario"]["spawn_clearance"]
    assert world_config(saved).env.scenario.spawn_clearance == 0.0
