"""The cattle presets of conf/env/cattle/: each one's behaviour, and randomness that follows the scenario."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from herdctl import metrics
from herdctl.config.cattle import CattleConfig
from herdctl.config.hydra import compose
from herdctl.config.mapping import to_container
from herdctl.config.schema import world_config
from herdctl.errors import ConfigError
from herdctl.evaluate.command import evaluate
from herdctl.evaluate.plan import plan_evaluation
from herdctl.tracking import RunFolder
from herdctl.world import HerdingWorld
from herdctl.world.cattle import Herd, counter_normals

PRESETS = sorted(p.stem for p in (Path(__file__).parent.parent / "conf" / "env" / "cattle").glob("*.yaml"))
DT = 1.0 / 60.0
CBF_STANDOFF = 1.6  # m, conf/controller/cbf.yaml nominal.animal_distance


def cattle(preset: str, *overrides: str) -> CattleConfig:
    return world_config(compose([f"env/cattle={preset}", *overrides])).env.cattle


def grid_herd(worlds: int = 1, spacing: float = 1.0) -> np.ndarray:
    grid = np.stack(np.meshgrid(np.arange(4.0), np.arange(4.0)), -1).reshape(-1, 2) * spacing
    return np.broadcast_to(grid - grid.mean(0), (worlds, 16, 2)).copy()


def test_every_preset_composes_validates_and_carries_its_name() -> None:
    assert {"still", "authors", "moving", "grazing", "panic", "laggards"} <= set(PRESETS)
    for preset in PRESETS:
        assert cattle(preset).name == preset
    with pytest.raises(ConfigError, match=r"'env/cattle/stampede': allowed authors, grazing, laggards"):
        compose(["env/cattle=stampede"])


def test_the_default_is_the_still_herd_with_every_term_off() -> None:
    composed = to_container(compose([]))["env"]["cattle"]
    assert composed == to_container(compose(["env/cattle=still"]))["env"]["cattle"]
    # The schema's defaults are the default config's env.cattle (herdctl.config.defaults.conf_defaults).
    still = CattleConfig()
    assert not still.stochastic and not still.group_objective.enabled and not still.panic.enabled
    assert still.drone_repulsion_radius == 1.1 and still.acceleration_scale == 1.0


def _travel(config: CattleConfig, seconds: float, worlds: int = 4) -> tuple[np.ndarray, np.ndarray]:
    """Centroid displacement ``(W,)`` and final positions of a herd stepped with no drones at all."""
    herd = Herd(config, worlds, DT)
    pos = grid_herd(worlds)
    vel = np.zeros_like(pos)
    herd.reset(np.arange(worlds), pos.mean(1), [np.random.SeedSequence(s) for s in range(worlds)])
    start = pos.mean(1)
    for _ in range(int(seconds / DT)):
        pos, vel = herd.step(pos, vel)
    return np.linalg.norm(pos.mean(1) - start, axis=1), pos


def test_a_moving_herd_travels_without_drones_and_stays_together() -> None:
    moving, positions = _travel(cattle("moving"), 30.0)
    still, _ = _travel(cattle("still"), 30.0)
    config = cattle("moving")
    expected = config.group_objective.drift_speed * 30.0
    assert (moving > 0.5 * expected).all() and (moving < 1.2 * expected).all()
    assert still.max() < 0.3
    assert (metrics.herd_fragmentation(positions, radius=1.5) == 1).all()
    # Each world drifts its own way: the heading is drawn per scenario.
    directions = positions.mean(1) / np.linalg.norm(positions.mean(1), axis=1, keepdims=True)
    assert (directions @ directions.T).min() < 0.9


def test_a_herder_ringing_at_the_cbf_standoff_pushes_the_moving_herd_and_not_the_still_one() -> None:
    cows = grid_herd()
    edge = np.linalg.norm(cows[0], axis=1).max()
    angles = np.linspace(0.0, 2.0 * np.pi, 8, endpoint=False)
    ring = (edge + CBF_STANDOFF + 1e-6) * np.stack([np.cos(angles), np.sin(angles)], -1)[None]
    mask = np.ones((1, 8), dtype=bool)
    gap = np.linalg.norm(cows[0][:, None] - ring[0][None], axis=-1).min()
    assert gap >= CBF_STANDOFF
    still = Herd(cattle("still"), 1, DT).model.drone_repulsion(cows, ring, mask)
    moving = Herd(cattle("moving"), 1, DT).model.drone_repulsion(cows, ring, mask)
    assert np.abs(still).max() == 0.0
    inward = -(moving[0] * cows[0]).sum(-1) / np.linalg.norm(cows[0], axis=1)
    corner = np.linalg.norm(cows[0], axis=1) > edge - 1e-9
    assert (inward[corner] > 0.1).all()  # the outermost cows are pushed towards the centre, > 0.1 m/s^2


def test_the_authors_herd_walks_to_their_consensus_point() -> None:
    config = cattle("authors")
    herd = Herd(config, 1, DT)
    pos = grid_herd() + np.array([8.0, -6.0])
    vel = np.zeros_like(pos)
    herd.reset(np.arange(1), pos.mean(1), None)
    target = np.array(config.group_objective.target)
    before = np.linalg.norm(pos.mean(1)[0] - target)
    for _ in range(int(20 / DT)):
        pos, vel = herd.step(pos, vel)
    after = np.linalg.norm(pos.mean(1)[0] - target)
    assert before - after > 0.8 * config.max_speed * 20  # close to top speed all the way
    d = np.linalg.norm(pos[0][:, None] - pos[0][None], axis=-1)
    np.fill_diagonal(d, np.inf)
    assert d.min() > 0.6  # the repulsive lattice keeps the cows apart


def test_grazing_noise_has_its_configured_size() -> None:
    # One cow alone (no lattice neighbours): its velocity is the Ornstein-Uhlenbeck process of the config.
    config = dataclasses.replace(cattle("grazing"), count=1)
    worlds = 400
    herd = Herd(config, worlds, DT)
    pos, vel = np.zeros((worlds, 1, 2)), np.zeros((worlds, 1, 2))
    streams = [np.random.SeedSequence(7, spawn_key=(w,)) for w in range(worlds)]
    herd.reset(np.arange(worlds), pos.mean(1), streams)
    for _ in range(int(4 * config.grazing.correlation_time / DT)):
        pos, vel = herd.step(pos, vel)
    assert vel.std() == pytest.approx(config.grazing.speed_sd, rel=0.1)
    assert np.abs(vel.mean()) < 0.2 * config.grazing.speed_sd


def test_panic_raises_the_top_speed_near_a_drone_only() -> None:
    config = cattle("panic")
    cow = np.zeros((2, 1, 2))
    drone = np.array([[[0.3, 0.0]], [[5.0, 0.0]]])  # near world 0's cow; far from world 1's
    mask = np.ones((2, 1), dtype=bool)
    out = {}
    for name in ("still", "panic"):
        herd = Herd(dataclasses.replace(cattle(name), count=1), 2, DT)
        herd.reset(np.arange(2), cow.mean(1), None)
        pos, vel = cow.copy(), np.zeros_like(cow)
        for _ in range(30):
            pos, vel = herd.step(pos, vel, drone, mask)
        out[name] = np.linalg.norm(vel[:, 0], axis=-1)
    assert out["still"][0] == pytest.approx(0.2)
    assert out["panic"][0] > 2.5 * 0.2 and out["panic"][0] <= config.panic.flight_speed + 1e-9
    assert out["panic"][1] == 0.0  # no drone near: the cow stands


def test_laggards_are_drawn_per_scenario_and_react_late() -> None:
    config = cattle("laggards")
    world = HerdingWorld(world_config(compose(["env/cattle=laggards"])), 3, seed=5)
    world.reset(scenario_ids=np.array([1, 2, 1]))
    lag = world.herd.laggard
    assert (lag.sum(1) == round(config.laggards.fraction * config.count)).all()
    np.testing.assert_array_equal(lag[0], lag[2])
    assert not np.array_equal(lag[0], lag[1])
    # A drone appears beside the herd: prompt cows feel its full push at once, laggards (without a dead
    # time) a fraction of it.
    herd = Herd(dataclasses.replace(config, laggards=dataclasses.replace(config.laggards, delay=0.0)), 1, DT)
    pos = grid_herd()
    herd.reset(np.arange(1), pos.mean(1), [np.random.SeedSequence(3)])
    drone = pos[:, :1] + np.array([0.5, 0.0])
    mask = np.ones((1, 1), dtype=bool)
    prompt = herd.model.drone_repulsion(pos, drone, mask)
    herd.step(pos, np.zeros_like(pos), drone, mask)
    late = herd.lagged_push[0]
    assert np.allclose(late, prompt[0] * DT / config.laggards.reaction_time)


def _lone_cow_speed(config: CattleConfig, distance: float, seconds: float = 3.0) -> float:
    """The speed a lone cow reaches with a drone following it ``distance`` m behind (at the cow's west)."""
    herd = Herd(dataclasses.replace(config, count=1), 1, DT)
    herd.reset(np.arange(1), np.zeros((1, 2)), None)
    pos, vel = np.zeros((1, 1, 2)), np.zeros((1, 1, 2))
    mask = np.ones((1, 1), dtype=bool)
    for _ in range(int(seconds / DT)):
        pos, vel = herd.step(pos, vel, pos + np.array([-distance, 0.0]), mask)
    return float(np.linalg.norm(vel[0, 0]))


def test_panic_flight_speed_rises_sharply_as_a_drone_comes_near() -> None:
    panic, still = cattle("panic"), cattle("still")
    p = panic.panic
    distances = [0.3, 0.5, 0.8, 1.0, 1.5, 3.0]
    speeds = [_lone_cow_speed(panic, d) for d in distances]
    # The cow flees at the flight speed of the drone's distance, v_f(d) = v + (v_flight - v) s(d) ...
    for d, speed in zip(distances[:4], speeds[:4], strict=True):
        rise = 1.0 / (1.0 + np.exp((d - p.radius) / p.sharpness))
        assert speed == pytest.approx(panic.max_speed + (p.flight_speed - panic.max_speed) * rise, abs=0.02)
    # ... which rises sharply: 5x the calm top speed at 0.3 m, 3x at the radius, near calm at 1 m, and
    # nothing beyond the flight zone (the drones' 1.1 m reaction radius).
    assert speeds[0] > 0.95 * p.flight_speed and speeds[2] == pytest.approx(0.6, abs=0.02)
    assert all(a >= b for a, b in zip(speeds, speeds[1:], strict=False))
    assert speeds[4] == 0.0 and speeds[5] == 0.0
    # The still herd's cow walks off at its top speed whatever the distance inside the reaction radius.
    assert [_lone_cow_speed(still, d) for d in (0.3, 0.8)] == pytest.approx([0.2, 0.2])


def test_a_panicking_cow_flees_straight_away_from_the_drone_in_a_herd() -> None:
    """Inside a herd the flight term overrides the neighbours' pull: the edge cow with a drone 0.3 m off it
    runs faster than any cow of the still herd can, and away from the drone."""
    out = {}
    for name in ("still", "panic"):
        herd = Herd(cattle(name), 1, DT)
        pos = grid_herd()
        herd.reset(np.arange(1), pos.mean(1), None)
        vel = np.zeros_like(pos)
        drone = pos[:, :1] + np.array([-0.3, -0.3]) / np.sqrt(2.0)  # off the south-west corner cow
        for _ in range(30):
            pos, vel = herd.step(pos, vel, drone, np.ones((1, 1), dtype=bool))
        out[name] = vel[0, 0]
    assert np.linalg.norm(out["still"]) <= 0.2 + 1e-9
    assert np.linalg.norm(out["panic"]) > 0.4
    away = np.array([1.0, 1.0]) / np.sqrt(2.0)
    assert out["panic"] @ away > 0.9 * np.linalg.norm(out["panic"])


def test_laggards_feel_a_drone_only_after_their_delay_then_through_the_lag() -> None:
    config = cattle("laggards")
    lag = config.laggards
    delay_steps = int(round(lag.delay / DT))
    assert delay_steps == 60  # the preset's 1 s at 60 Hz
    herd = Herd(config, 1, DT)
    pos = grid_herd()
    herd.reset(np.arange(1), pos.mean(1), [np.random.SeedSequence(3)])
    drone = pos[:, :1] + np.array([0.5, 0.0])
    mask = np.ones((1, 1), dtype=bool)
    push = herd.model.drone_repulsion(pos, drone, mask)[0]
    assert np.abs(push).max() > 0
    felt = []
    for _ in range(delay_steps + 30):  # the herd held in place: the drone's push stays the same
        herd.step(pos, np.zeros_like(pos), drone, mask)
        felt.append(herd.lagged_push[0].copy())
    # Nothing at all for the dead time ...
    assert all(np.abs(f).max() == 0.0 for f in felt[:delay_steps])
    # ... then the first-order lag of the push, k steps after the delay.
    rate = DT / lag.reaction_time
    for k in (1, 10, 30):
        np.testing.assert_allclose(felt[delay_steps + k - 1], push * (1.0 - (1.0 - rate) ** k), atol=1e-12)
    # In the world: the same cow with a drone held 0.4 m off it for the dead time moves less than half of
    # what it moves when it is prompt (the same scenario without laggards)
    moved = {}
    for fraction in ("0.25", "0.0"):
        config = world_config(
            compose(
                [
                    "env/cattle=laggards",
                    f"env.cattle.laggards.fraction={fraction}",
                    "drones.min=3",
                    "drones.max=3",
                ]
            )
        )
        world = HerdingWorld(config, 1, seed=5)
        world.reset(scenario_ids=np.array([1]), drone_counts=3)
        if fraction != "0.0":
            cow = int(np.flatnonzero(world.herd.laggard[0])[0])
        start = world.cattle_pos[0, cow].copy()
        for _ in range(delay_steps):
            xy = world.cattle_pos[0].mean(0) + np.array([[30.0, 0.0], [30.0, 5.0], [30.0, 10.0]])
            outward = world.cattle_pos[0, cow] - world.cattle_pos[0].mean(0)
            xy[0] = world.cattle_pos[0, cow] - 0.4 * outward / np.linalg.norm(outward)  # inside, pushing out
            world.drones.reset(np.arange(1), xy[None], world.drone_mask)  # the drones placed by hand
            world.step(np.zeros_like(world.drone_pos))
        moved[fraction] = float(np.linalg.norm(world.cattle_pos[0, cow] - start))
    # (not 0: the drone pushes the laggard's prompt neighbours too, and the lattice passes some of it on)
    assert moved["0.0"] > 0.1 and moved["0.25"] < 0.5 * moved["0.0"]


def _trajectory(preset: str, ids: list[int], counts: list[int], steps: int) -> np.ndarray:
    config = world_config(compose([f"env/cattle={preset}", "drones.max=12"]))
    world = HerdingWorld(config, len(ids), seed=11)
    world.reset(scenario_ids=np.array(ids), drone_counts=np.array(counts))
    out = []
    for _ in range(steps):
        towards = world.cattle_pos.mean(1, keepdims=True) - world.drone_pos
        world.step(0.8 * towards)
        out.append(world.cattle_pos.copy())
    return np.stack(out, 1)  # (W, T, n, 2)


@pytest.mark.parametrize("preset", ["moving", "laggards", "panic"])
def test_a_worlds_herd_does_not_depend_on_the_worlds_stepped_with_it(preset: str) -> None:
    together = _trajectory(preset, [3, 8, 21], [4, 8, 12], 400)
    for j, (sid, count) in enumerate(zip([3, 8, 21], [4, 8, 12], strict=True)):
        alone = _trajectory(preset, [sid], [count], 400)
        np.testing.assert_array_equal(together[j], alone[0])  # bit for bit


def test_the_herds_randomness_follows_the_scenario_not_the_drone_count() -> None:
    # Drones held at their spawn, far from the herd: only the scenario decides what the herd does.
    config = world_config(compose(["env/cattle=moving", "drones.max=12"]))
    runs = []
    for count in (4, 12):
        world = HerdingWorld(config, 2, seed=11)
        world.reset(scenario_ids=np.array([0, 1]), drone_counts=count)
        for _ in range(300):
            world.step(np.zeros((2, 12, 2)))
        runs.append(world.cattle_pos.copy())
    np.testing.assert_array_equal(runs[0], runs[1])
    assert not np.array_equal(runs[0][0] - runs[0][0].mean(0), runs[0][1] - runs[0][1].mean(0))


def test_counter_normals_are_standard_and_pure() -> None:
    keys = np.arange(1, 2001, dtype=np.uint64) * np.uint64(0x1234567)
    steps = np.zeros(2000, dtype=np.int64) + 17
    z = counter_normals(keys, steps, 0, 50)
    assert z.shape == (2000, 50, 2)
    assert abs(z.mean()) < 0.01 and z.std() == pytest.approx(1.0, abs=0.01)
    assert abs(np.corrcoef(z[..., 0].ravel(), z[..., 1].ravel())[0, 1]) < 0.01
    np.testing.assert_array_equal(counter_normals(keys[5:6], steps[5:6], 0, 50)[0], z[5])
    other_step = counter_normals(keys, steps + 1, 0, 50)
    other_stream = counter_normals(keys, steps, 1, 50)
    for w in (other_step, other_stream):
        assert abs(np.corrcoef(z.ravel(), w.ravel())[0, 1]) < 0.01


def test_a_policy_trained_on_the_still_herd_evaluates_on_any_preset(tiny_run, tmp_path: Path) -> None:
    trained = RunFolder.open(tiny_run.output_dir).load_config()
    assert trained.env.cattle.name == "still"
    small = ["eval.drone_counts=[4]", "eval.episodes=2", "eval.episode_seconds=2"]
    folder = evaluate([f"run={tiny_run.output_dir}", "env/cattle=moving", *small, f"out={tmp_path / 'm'}"])
    used = RunFolder.open(folder).load_config().env.cattle
    assert used.name == "moving" and used.drone_repulsion_radius == cattle("moving").drone_repulsion_radius
    assert json.loads((folder / "summary.json").read_text())["cattle"] == "moving"
    # A key override on top of the preset still applies; without the preset the run's own herd is kept.
    plan = plan_evaluation([f"run={tiny_run.output_dir}", "env/cattle=panic", "env.cattle.panic.radius=0.5"])
    assert plan.env.world.env.cattle.name == "panic" and plan.env.world.env.cattle.panic.radius == 0.5
    kept = plan_evaluation([f"run={tiny_run.output_dir}"]).env.world.env.cattle
    assert kept == world_config(trained).env.cattle
