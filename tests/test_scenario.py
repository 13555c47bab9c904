"""Seeded scenarios: the paper's spawn distribution, reproducibility, pairing across drone counts."""

from __future__ import annotations

import dataclasses
import hashlib

import numpy as np
import pytest

from herdctl.config.cattle import CattleConfig
from herdctl.config.schema import DronesConfig, EnvConfig, WorldConfig
from herdctl.errors import ConfigError
from herdctl.world.scenario import sample_scenarios


def digest(*arrays: np.ndarray) -> str:
    h = hashlib.sha256()
    for a in arrays:
        h.update(np.ascontiguousarray(a).tobytes())
    return h.hexdigest()[:16]


def test_spawn_follows_the_paper_distribution(world_config: WorldConfig) -> None:
    sc = sample_scenarios(world_config, seed=0, scenario_ids=np.arange(50))
    distance = np.linalg.norm(sc.herd_centre, axis=1)
    assert distance.min() >= 8.0 and distance.max() <= 13.0
    rel = sc.cattle_xy - sc.herd_centre[:, None]
    assert np.abs(rel).max() <= 2.0
    d = np.linalg.norm(sc.cattle_xy[:, :, None] - sc.cattle_xy[:, None], axis=-1)
    d[:, np.arange(16), np.arange(16)] = np.inf
    assert d.min() >= 0.8
    assert np.abs(sc.drone_xy).max() <= 1.5
    assert sc.drone_count.min() >= 4 and sc.drone_count.max() <= 12
    assert len(set(sc.drone_count.tolist())) > 4  # drawn, not fixed
    bearings = np.arctan2(sc.herd_centre[:, 1], sc.herd_centre[:, 0])
    assert np.histogram(bearings, bins=4, range=(-np.pi, np.pi))[0].min() > 0  # all quadrants


def test_same_seed_same_arrays_and_different_seeds_differ(world_config: WorldConfig) -> None:
    a = sample_scenarios(world_config, seed=3, scenario_ids=np.arange(5))
    b = sample_scenarios(world_config, seed=3, scenario_ids=np.arange(5))
    c = sample_scenarios(world_config, seed=4, scenario_ids=np.arange(5))
    assert digest(a.cattle_xy, a.drone_xy, a.drone_count) == digest(b.cattle_xy, b.drone_xy, b.drone_count)
    assert not np.array_equal(a.cattle_xy, c.cattle_xy)
    # A scenario depends on its id alone, not on which other ids are sampled with it.
    single = sample_scenarios(world_config, seed=3, scenario_ids=np.array([4]))
    np.testing.assert_array_equal(single.cattle_xy[0], a.cattle_xy[4])


def test_scenarios_are_the_same_on_every_machine(world_config: WorldConfig) -> None:
    # Golden digest: sampling uses only exactly-rounded IEEE operations, so this holds bit for bit anywhere.
    sc = sample_scenarios(world_config, seed=0, scenario_ids=np.arange(3))
    assert digest(sc.cattle_xy, sc.drone_xy, sc.drone_count) == GOLDEN


GOLDEN = "d67921d4a72eeae1"  # seed 0, scenarios 0-2, default config (little-endian float64)


def test_forcing_the_drone_count_keeps_the_herd(world_config: WorldConfig) -> None:
    free = sample_scenarios(world_config, seed=1, scenario_ids=np.arange(4))
    forced = sample_scenarios(world_config, seed=1, scenario_ids=np.arange(4), drone_counts=6)
    np.testing.assert_array_equal(free.cattle_xy, forced.cattle_xy)
    np.testing.assert_array_equal(free.drone_xy, forced.drone_xy)
    assert np.all(forced.drone_count == 6)
    assert forced.drone_mask.sum(1).tolist() == [6, 6, 6, 6]
    with pytest.raises(ConfigError, match="drone count 13"):
        sample_scenarios(world_config, seed=1, scenario_ids=np.arange(1), drone_counts=13)


def test_large_herds_get_a_wider_spawn_square() -> None:
    cfg = WorldConfig(env=EnvConfig(cattle=CattleConfig(count=200)), drones=DronesConfig(min=24, max=24))
    sc = sample_scenarios(cfg, seed=0, scenario_ids=np.arange(1))
    d = np.linalg.norm(sc.cattle_xy[0, :, None] - sc.cattle_xy[0, None], axis=-1)
    np.fill_diagonal(d, np.inf)
    assert d.min() >= 0.8
    assert np.abs(sc.cattle_xy[0] - sc.herd_centre[0]).max() > 2.0


def test_negative_seed_is_rejected(world_config: WorldConfig) -> None:
    with pytest.raises(ConfigError, match="seed=-1"):
        sample_scenarios(world_config, seed=-1, scenario_ids=np.arange(1))
    with pytest.raises(ConfigError, match="scenario ids"):
        sample_scenarios(dataclasses.replace(world_config), seed=0, scenario_ids=np.array([-2]))


def _grid_world(world_config: WorldConfig, herd_origin: str) -> WorldConfig:
    scenario = dataclasses.replace(world_config.env.scenario, drone_spawn="grid", herd_origin=herd_origin)
    return dataclasses.replace(world_config, env=dataclasses.replace(world_config.env, scenario=scenario))


def test_the_herd_measured_from_the_drones_never_starts_lost(world_config: WorldConfig) -> None:
    ids = np.arange(200)
    by_origin = sample_scenarios(
        _grid_world(world_config, "origin"), seed=0, scenario_ids=ids, drone_counts=12
    )
    by_drones = sample_scenarios(
        _grid_world(world_config, "drones"), seed=0, scenario_ids=ids, drone_counts=12
    )

    def gap(sc) -> np.ndarray:  # herd centre to the flying drones' centroid, m
        return np.linalg.norm(sc.herd_centre - sc.drone_xy[:, :12].mean(1), axis=1)

    # The authors' rule (from the origin): a 12-drone grid is centred ~4.5 m away, so some herds start
    # beyond the 15 m "herd lost" limit; measured from the drones, every gap is the drawn 8-13 m.
    assert (gap(by_origin) > 15.0).any()
    assert gap(by_drones).min() >= 8.0 - 1e-9 and gap(by_drones).max() <= 13.0 + 1e-9
    # The same draws: drones where they were, each herd the same shape about its centre.
    np.testing.assert_array_equal(by_origin.drone_xy, by_drones.drone_xy)
    np.testing.assert_allclose(
        by_drones.cattle_xy - by_drones.herd_centre[:, None],
        by_origin.cattle_xy - by_origin.herd_centre[:, None],
        atol=1e-12,
    )


def test_an_unknown_herd_origin_is_refused(world_config: WorldConfig) -> None:
    with pytest.raises(ConfigError, match=r"herd_origin='drone' is unknown: allowed origin, drones"):
        _grid_world(world_config, "drone").env.scenario.validate("env.scenario")
