"""The Strombom (2014) collect-and-drive herder split over angular sectors (herdctl.control.strombom): the
rule's choice of target on hand-built herds, its sectors, its score against the random floor, behind the
full shield, and its determinism."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pytest

from herdctl import metrics
from herdctl.config.hydra import compose
from herdctl.config.schema import world_config
from herdctl.control import RandomController, StrombomConfig, StrombomController
from herdctl.control.strombom import angular_gaps
from herdctl.errors import ConfigError
from herdctl.evaluate.command import evaluate
from herdctl.world import HerdingWorld

D_LATTICE = 1.0  # m, env.cattle.lattice_distance of the still herd: r_a by default


def _herd(n: int = 16, spread: float = 0.5) -> np.ndarray:
    """``(1, n, 2)`` a compact herd on a 4-wide grid centred on the origin, ``spread`` m apart."""
    i = np.arange(n)
    xy = np.stack([i % 4, i // 4], axis=-1) * spread
    return (xy - xy.mean(0))[None].astype(float)


def _plan(config: StrombomConfig, drones: list[tuple[float, float]], cows: np.ndarray):
    pos = np.asarray(drones, dtype=float)[None]
    mask = np.ones(pos.shape[:2], dtype=bool)
    target = np.zeros((1, 2)) if config.mode == "drive" else None  # drive to the origin
    return StrombomController(config).plan(pos, mask, cows, D_LATTICE, target)


# -- the rule on hand-built geometries -----------------------------------------------------------------
def test_the_published_thresholds_are_r_a_n_to_two_thirds_and_r_a_root_n():
    r_a, f, drive = StrombomController().parameters(16, D_LATTICE)
    assert (r_a, f, drive) == pytest.approx((1.0, 16 ** (2 / 3), 4.0))
    custom = StrombomController(StrombomConfig(agent_distance=2.0, drive_distance=3.0))
    assert custom.parameters(27, D_LATTICE) == pytest.approx((2.0, 18.0, 3.0))


def test_a_compact_herd_is_driven_from_behind_by_one_driver_without_an_arc():
    cows = _herd() + [5.0, 0.0]  # GCM at (5, 0); the target is the origin, so "behind" is +x
    plan = _plan(StrombomConfig(mode="drive", drive_arc=0.0), [(9.0, 1.0)], cows)
    assert not plan.collecting.any() and plan.driving.all()
    # Strombom's driving bearing (from the target through the GCM), just behind the herd's back.
    assert plan.goal_bearing[0, 0] == pytest.approx(0.0)
    assert plan.goal_radius[0, 0] == pytest.approx(plan.sector_radius[0, 0] + 0.8)


def test_an_outlier_beyond_f_n_is_collected_from_behind():
    cows = _herd() + [5.0, 0.0]
    cows[0, 3] = [5.0, 8.0]  # 8 m from the herd's core, ~7.5 m from the GCM: beyond f(16) = 6.35 m
    centre = cows[0].mean(0)
    plan = _plan(StrombomConfig(mode="drive", drive_arc=0.0), [(9.0, 1.0)], cows)
    assert plan.collecting.all() and not plan.driving.any() and plan.furthest[0, 0] == 3
    away = (cows[0, 3] - centre) / np.linalg.norm(cows[0, 3] - centre)
    np.testing.assert_allclose(plan.goal[0, 0], cows[0, 3] + 0.8 * away, atol=1e-12)
    # The same cow inside f(N) (a larger threshold) is left alone: the drone drives again.
    plan = _plan(StrombomConfig(mode="drive", drive_arc=0.0, collect_threshold=10.0), [(9.0, 1.0)], cows)
    assert not plan.collecting.any() and plan.driving.all()


def test_each_drone_collects_only_in_its_own_sector():
    cows = _herd()
    cows[0, 0] = [0.0, 9.0]  # an outlier to the north
    c = cows[0].mean(0)
    drones = [tuple(c + off) for off in ([0.0, 6.0], [0.0, -6.0], [6.0, 0.0], [-6.0, 0.0])]
    plan = _plan(StrombomConfig(), drones, cows)
    np.testing.assert_array_equal(plan.collecting[0], [True, False, False, False])
    assert plan.furthest[0, 0] == 0
    # The south drone holds the middle of its sector, just outside its part of the herd.
    south = plan.goal_radius[0, 1]
    assert south == pytest.approx(max(4.0, plan.sector_radius[0, 1] + 1.5))
    assert plan.goal_bearing[0, 1] == pytest.approx(-np.pi / 2)


def test_holding_drones_move_to_the_middle_of_their_sectors():
    # Three drones bunched to the east of the herd: the outer two are sent round it, the middle one stays.
    deg = np.deg2rad([-20.0, 0.0, 20.0])
    drones = [(10 * np.cos(a), 10 * np.sin(a)) for a in deg]
    plan = _plan(StrombomConfig(), drones, _herd())
    np.testing.assert_allclose(plan.gap_ccw[0], np.deg2rad([20.0, 20.0, 320.0]))
    np.testing.assert_allclose(plan.gap_cw[0], np.deg2rad([320.0, 20.0, 20.0]))
    np.testing.assert_allclose(plan.goal_bearing[0], np.deg2rad([-95.0, 0.0, 95.0]), atol=1e-12)


def test_angular_gaps_skip_padded_slots_and_a_lone_drone_owns_the_circle():
    bearing = np.array([[0.0, 2.0, -2.0, 0.0], [1.0, 0.0, 0.0, 0.0]])
    mask = np.array([[True, True, True, False], [True, False, False, False]])
    ccw, cw = angular_gaps(bearing, mask)
    np.testing.assert_allclose(ccw[0], [2.0, 2 * np.pi - 4.0, 2.0, 0.0])
    np.testing.assert_allclose(cw[0], [2.0, 2.0, 2 * np.pi - 4.0, 0.0])
    np.testing.assert_allclose(ccw[1], [2 * np.pi, 0, 0, 0])
    np.testing.assert_allclose(cw[1], [2 * np.pi, 0, 0, 0])


def test_commands_spiral_round_the_herd_stop_closing_near_a_cow_and_respect_the_bounds():
    config = world_config(compose(["drones.min=4", "drones.max=6", "shield=off"]))
    world = HerdingWorld(config, 2, seed=0)
    world.reset(scenario_ids=np.arange(2), drone_counts=4)
    controller = StrombomController()
    command = controller.act(world)
    assert np.linalg.norm(command, axis=-1).max() <= 1.5 + 1e-9
    assert not command[~world.drone_mask].any()
    # A drone right next to a cow, its goal beyond the cow: it does not close on it.
    cow = world.cattle_pos[0, 0]
    centre = world.cattle_pos[0].mean(0)
    away = (cow - centre) / np.linalg.norm(cow - centre)
    world.drones.position[0, 0] = cow - 0.3 * away  # between the cow and the herd's centre
    command = controller.act(world)
    to_cow = world.cattle_pos[0] - world.drone_pos[0, 0]
    near = to_cow[np.linalg.norm(to_cow, axis=-1).argmin()]
    assert command[0, 0] @ near <= 1e-9


def test_bad_config_is_refused_by_name():
    with pytest.raises(
        ConfigError, match=r"controller.mode='push' is unknown: allowed auto, encircle, drive"
    ):
        StrombomConfig.from_mapping({"name": "strombom", "mode": "push"})
    with pytest.raises(ConfigError, match=r"controller.max_speed=0.0 is out of range: allowed > 0 m/s"):
        StrombomConfig.from_mapping({"max_speed": 0})
    with pytest.raises(ConfigError, match=r"unknown key controller.speed"):
        StrombomConfig.from_mapping({"speed": 1.0})


# -- episodes ---------------------------------------------------------------------------------------------
def _final_effectiveness(controller, drones: int, worlds: int = 4, seconds: float = 30.0) -> np.ndarray:
    config = world_config(compose([f"drones.min={drones}", f"drones.max={drones}"]))
    world = HerdingWorld(config, worlds, seed=0)
    world.reset(scenario_ids=np.arange(worlds), drone_counts=drones)
    controller.reset(world)
    for _ in range(round(seconds * 60)):
        world.step(controller.act(world))
    return metrics.effectiveness(world.drone_pos, world.cattle_pos, world.drone_mask)


@pytest.mark.parametrize("drones", [4, 8])
def test_it_beats_the_random_floor_on_effectiveness(drones):
    ours = _final_effectiveness(StrombomController(), drones)
    floor = _final_effectiveness(RandomController(seed=0), drones)
    assert ours.mean() >= floor.mean() + 50.0, (ours, floor)
    assert (ours >= 90.0).all(), ours


def test_it_is_deterministic_for_a_seed():
    a = _final_effectiveness(StrombomController(), 6, worlds=2, seconds=5.0)
    config = world_config(compose(["drones.min=6", "drones.max=6"]))
    runs = []
    for _ in range(2):
        world = HerdingWorld(config, 2, seed=0)
        world.reset(scenario_ids=np.arange(2), drone_counts=6)
        controller = StrombomController()
        for _ in range(300):
            world.step(controller.act(world))
        runs.append((world.drone_pos.copy(), world.cattle_pos.copy()))
    np.testing.assert_array_equal(runs[0][0], runs[1][0])
    np.testing.assert_array_equal(runs[0][1], runs[1][1])
    np.testing.assert_array_equal(a, metrics.effectiveness(runs[0][0], runs[0][1]))


def test_eval_behind_the_full_shield_is_safe_and_scores(tmp_path: Path):
    small = [
        "eval.drone_counts=[4,8]",
        "eval.episodes=2",
        "eval.episode_seconds=30",
        "eval.trajectory_episodes=0",
    ]
    folder = evaluate(["controller=strombom", "shield=full", *small, f"out={tmp_path / 's'}"])
    with open(folder / "episodes.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 4
    for r in rows:
        assert r["controller"] == "strombom" and r["shield"] == "full" and r["ending"] == "time_limit"
        assert int(r["unsafe_drone_steps"]) == 0 and int(r["unsafe_cow_steps"]) == 0
        assert float(r["final_effectiveness"]) >= 90.0, r
