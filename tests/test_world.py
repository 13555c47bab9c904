"""The batched world: resets, stepping, masks and determinism."""

from __future__ import annotations

import numpy as np
import pytest

from herdctl.config.schema import DronesConfig, EnvConfig, WorldConfig
from herdctl.errors import ConfigError
from herdctl.world import HerdingWorld


def run(world: HerdingWorld, steps: int, seed: int = 0) -> None:
    rng = np.random.default_rng(seed)
    for _ in range(steps):
        world.step(rng.uniform(-2.5, 2.5, size=(world.n_worlds, world.n_slots, 2)))


def test_shapes_and_masks(world_config: WorldConfig) -> None:
    world = HerdingWorld(world_config, n_worlds=8, seed=0)
    world.reset()
    assert world.cattle_pos.shape == (8, 16, 2)
    assert world.drone_pos.shape == (8, 12, 2)
    assert world.own_state().shape == (8, 12, 10)
    counts = world.drone_count
    assert np.all((counts >= 4) & (counts <= 12))
    # Active slots come first, so slot k flies iff k < count.
    np.testing.assert_array_equal(world.drone_mask, np.arange(12)[None] < counts[:, None])
    run(world, 10)
    assert np.all(world.drone_pos[~world.drone_mask] == 0.0)
    assert np.all(world.steps == 10)


def test_same_seed_same_trajectory_bit_for_bit(world_config: WorldConfig) -> None:
    worlds = []
    for _ in range(2):
        world = HerdingWorld(world_config, n_worlds=4, seed=11)
        world.reset()
        run(world, 120)
        worlds.append(world)
    a, b = worlds
    np.testing.assert_array_equal(a.cattle_pos, b.cattle_pos)
    np.testing.assert_array_equal(a.drone_pos, b.drone_pos)
    other = HerdingWorld(world_config, n_worlds=4, seed=12)
    other.reset()
    run(other, 120)
    assert not np.array_equal(a.cattle_pos, other.cattle_pos)


def test_reset_of_some_worlds_leaves_the_others_and_gives_fresh_scenarios(world_config: WorldConfig) -> None:
    world = HerdingWorld(world_config, n_worlds=4, seed=0)
    world.reset()
    run(world, 30)
    kept = world.cattle_pos[[0, 2]].copy()
    first_ids = world.scenario_id.copy()
    world.reset(np.array([1, 3]))
    np.testing.assert_array_equal(world.cattle_pos[[0, 2]], kept)
    assert world.steps.tolist() == [30, 0, 30, 0]
    assert set(world.scenario_id[[1, 3]].tolist()).isdisjoint(first_ids.tolist())
    assert len(set(world.scenario_id.tolist())) == 4


def test_explicit_scenarios_pair_across_drone_counts(world_config: WorldConfig) -> None:
    world = HerdingWorld(world_config, n_worlds=2, seed=5)
    world.reset(scenario_ids=np.array([7, 7]), drone_counts=np.array([4, 12]))
    np.testing.assert_array_equal(world.cattle_pos[0], world.cattle_pos[1])
    assert world.drone_count.tolist() == [4, 12]
    np.testing.assert_array_equal(world.drone_pos[0, :4], world.drone_pos[1, :4])


def test_large_herd_steps_without_nan() -> None:
    cfg = WorldConfig(env=EnvConfig(), drones=DronesConfig(min=24, max=24))
    cfg = WorldConfig(env=EnvConfig(cattle=type(cfg.env.cattle)(count=200)), drones=cfg.drones)
    world = HerdingWorld(cfg, n_worlds=1, seed=0)
    world.reset()
    run(world, 20)
    assert np.isfinite(world.cattle_pos).all()
    assert np.sqrt((world.cattle_vel**2).sum(-1)).max() <= 0.2 + 1e-12


@pytest.mark.parametrize(
    ("config", "message"),
    [
        (WorldConfig(drones=DronesConfig(min=8, max=6)), r"drones.min=8 .* <= drones.max \(6\)"),
        (WorldConfig(drones=DronesConfig(min=2, max=6)), r"drones.min=2 .*fewer than 3"),
        (WorldConfig(env=EnvConfig(backend="warp")), r"env.backend='warp' is unknown: allowed .*kinematic"),
    ],
)
def test_bad_world_configs_are_rejected_by_name(config: WorldConfig, message: str) -> None:
    with pytest.raises(ConfigError, match=message):
        HerdingWorld(config, n_worlds=1)
