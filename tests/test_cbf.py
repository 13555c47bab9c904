"""The rule-based CBF herder (herdctl.control.cbf): its law, its QP filter, and its behaviour over a small
paired protocol on the kinematic backend (safe, encircles, beats a random herder, drives when asked)."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
import yaml

from herdctl import metrics
from herdctl.config.cattle import CattleConfig
from herdctl.config.defaults import preset_config
from herdctl.config.schema import DroneConfig, EnvConfig, ShieldConfig, WorldConfig
from herdctl.control import (
    CBFConfig,
    CBFController,
    Controller,
    DriveConfig,
    RandomController,
    SafetyConfig,
    attraction_repulsion,
)
from herdctl.control.cbf import StepGeometry
from herdctl.errors import ConfigError
from herdctl.world import HerdingWorld
from herdctl.world.qp import solve_batch

CONF = Path(__file__).resolve().parent.parent / "conf" / "controller" / "cbf.yaml"
# The CBF herder is tested on its own barriers: no safety shield on its commands (the default has one).
OFF = preset_config(ShieldConfig, "shield", "shield/off")

# The small protocol: paired scenarios, three drone counts, 30 s episodes at 60 Hz.
SCENARIOS = np.arange(3)
COUNTS = (4, 8, 12)
SECONDS = 30.0


def _distances(world: HerdingWorld) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per world: smallest drone-drone distance, smallest drone-cow distance, and the largest distance
    from a drone to its nearest other drone (m)."""
    p, m = world.drone_pos, world.drone_mask
    dd = np.linalg.norm(p[:, :, None] - p[:, None], axis=-1)
    pair = m[:, :, None] & m[:, None] & ~np.eye(m.shape[1], dtype=bool)[None]
    dd = np.where(pair, dd, np.inf)
    dc = np.linalg.norm(p[:, :, None] - world.cattle_pos[:, None], axis=-1)
    dc = np.where(m[..., None], dc, np.inf)
    nearest = np.where(m, dd.min(-1), -np.inf)
    return dd.min((1, 2)), dc.min((1, 2)), nearest.max(-1)


def _run(controller: Controller, seconds: float, world_config: WorldConfig | None = None, **reset) -> dict:
    """Run one batch of paired episodes and record what the tests check."""
    world = HerdingWorld(world_config or WorldConfig(shield=OFF), len(reset["scenario_ids"]), seed=0)
    world.reset(**reset)
    controller.reset(world)
    W = world.n_worlds
    record = {
        "min_dd": np.full(W, np.inf),
        "min_dc": np.full(W, np.inf),
        "max_nearest": np.zeros(W),
        "inactive_command": 0.0,
        "finite": True,
    }
    for _ in range(round(seconds / world.dt)):
        command = controller.act(world)
        record["finite"] &= bool(np.isfinite(command).all())
        record["inactive_command"] = max(
            record["inactive_command"], float(np.abs(command[~world.drone_mask]).max(initial=0.0))
        )
        world.step(command)
        dd, dc, nearest = _distances(world)
        record["min_dd"] = np.minimum(record["min_dd"], dd)
        record["min_dc"] = np.minimum(record["min_dc"], dc)
        record["max_nearest"] = np.maximum(record["max_nearest"], nearest)
    record["effectiveness"] = metrics.effectiveness(world.drone_pos, world.cattle_pos, world.drone_mask)
    record["world"] = world
    return record


def _protocol_reset() -> dict:
    ids = np.tile(SCENARIOS, len(COUNTS))
    counts = np.repeat(COUNTS, len(SCENARIOS))
    return {"scenario_ids": ids, "drone_counts": counts}


@pytest.fixture(scope="module")
def cbf_run() -> dict:
    controller = CBFController()
    record = _run(controller, SECONDS, **_protocol_reset())
    record["controller"] = controller
    return record


@pytest.fixture(scope="module")
def random_run() -> dict:
    return _run(RandomController(seed=0), SECONDS, **_protocol_reset())


# -- the law and the solver ----------------------------------------------------------------------------
def test_attraction_repulsion_zero_at_d_attracts_beyond_repels_inside():
    d, scale, cap = 1.6, 2.0, 3.0
    r = np.array([0.0, 1.0, 1.6, 3.0, 50.0, np.inf])
    f = attraction_repulsion(r, d, scale, cap)
    assert f[2] == 0.0
    assert (f[:2] > 0).all() and (f[3:] < 0).all()
    assert f[-1] == -1.0 and f[-2] == pytest.approx(-1.0, abs=1e-9)
    expected = -((1.0 - np.exp(-(3.0 - d) / scale)) ** 3)
    assert f[3] == pytest.approx(expected)
    assert attraction_repulsion(np.array(-10.0), d, scale, cap) == cap  # saturated repulsion


def test_solve_batch_solves_projections_and_flags_infeasible():
    H = np.eye(2)
    target = np.array([[1.0, 2.0], [-1.0, 0.5]])
    rows = np.array(
        [[[1.0, 0.0], [0.0, 0.0]], [[1.0, 0.0], [-1.0, 0.0]]]
    )  # x0 <= 0; second: x0 <= -1, x0 >= 1
    upper = np.array([[0.0, 1.0], [-1.0, -1.0]])
    x, ok = solve_batch(H, -target, rows, upper)
    assert ok.tolist() == [True, False]
    np.testing.assert_allclose(x[0], [0.0, 2.0], atol=1e-12)


# -- configuration -------------------------------------------------------------------------------------
def test_the_preset_loads_strictly_and_in_range():
    data = yaml.safe_load(CONF.read_text())
    assert data["name"] == "cbf"
    CBFConfig.from_mapping(data)  # validates: nominal.animal_distance > safety.animal_distance + margin, ...


def test_config_errors_name_key_value_and_allowed():
    with pytest.raises(ConfigError, match=r"unknown key controller\.safety\.min_gap: allowed keys are"):
        CBFConfig.from_mapping({"safety": {"min_gap": 1.0}})
    with pytest.raises(
        ConfigError, match=r"controller\.safety\.drone_distance=-0\.1 is out of range: allowed > 0"
    ):
        CBFConfig.from_mapping({"safety": {"drone_distance": -0.1}})
    with pytest.raises(ConfigError, match=r"controller\.nominal\.animal_distance=0\.5 .*allowed > safety"):
        CBFConfig.from_mapping({"nominal": {"animal_distance": 0.5}})
    with pytest.raises(
        ConfigError, match=r"controller\.qp\.decay_rate=.fast. has the wrong type: expected a number"
    ):
        CBFConfig.from_mapping({"qp": {"decay_rate": "fast"}})


def test_limits_above_the_drones_are_refused_at_reset():
    world = HerdingWorld(WorldConfig(shield=OFF), 1)
    world.reset(scenario_ids=[0], drone_counts=4)
    controller = CBFController(CBFConfig(safety=SafetyConfig(max_speed=3.0)))
    with pytest.raises(
        ConfigError, match=r"safety\.max_speed=3\.0 .*allowed <= env\.drone\.max_speed \(2\.5"
    ):
        controller.reset(world)


# -- one step ------------------------------------------------------------------------------------------
def test_command_realises_the_filtered_acceleration_on_the_kinematic_backend():
    """v_cmd = v + tau u: the backend's next velocity is v + u dt, |u| and |v_cmd| within their bounds."""
    world = HerdingWorld(WorldConfig(shield=OFF), 3)
    world.reset(scenario_ids=[0, 1, 2], drone_counts=[4, 8, 12])
    controller = CBFController()
    controller.reset(world)
    drone = world.config.env.drone
    for _ in range(90):  # moving, so that v != 0
        world.step(controller.act(world))
    v0 = world.drone_vel.copy()
    command = controller.act(world)
    u = (command - v0) / drone.time_constant
    world.step(command)
    m = world.drone_mask
    np.testing.assert_allclose(((world.drone_vel - v0) / world.dt)[m], u[m], atol=1e-9)
    assert np.linalg.norm(u[m], axis=-1).max() <= drone.max_acceleration + 1e-12
    assert np.linalg.norm(command[m], axis=-1).max() <= drone.max_speed + 1e-12
    assert (command[~m] == 0).all()


def test_filter_passes_a_safe_nominal_unchanged_and_repairs_an_unsafe_one():
    world = HerdingWorld(WorldConfig(shield=OFF), 1)
    world.reset(scenario_ids=[0], drone_counts=4)
    controller = CBFController()
    controller.reset(world)
    # Two drones 1 m apart closing at 1.6 m/s: safe now, but coasting breaks their braking-distance CBF.
    pos, vel = world.drone_pos, world.drone_vel
    pos[0, :4] = [[0.0, 0.0], [1.0, 0.0], [-3.0, 3.0], [3.0, 3.0]]
    vel[0, :4] = [[0.8, 0.0], [-0.8, 0.0], [0.0, 0.0], [0.0, 0.0]]
    geo = StepGeometry(pos, vel, world.drone_mask, world.cattle_pos, world.cattle_vel)
    A, b, hard = controller.constraints(geo)
    braking = np.zeros_like(pos)
    braking[0, :2] = -3.0 * vel[0, :2]
    np.testing.assert_array_equal(controller.filter(geo, braking), braking)  # meets every row: untouched
    assert not controller.last_filtered.any()
    u = controller.filter(geo, np.zeros_like(pos))  # coasting
    assert controller.last_filtered[0, :4].tolist() == [True, True, False, False]
    x = controller.last_solution[0, :2]
    slack = (A[0, :2] @ x[..., None])[..., 0] - b[0, :2]
    assert (slack <= 1e-7).all()  # the QP's solution meets every row, hard ones without relaxation
    assert x[:, 3] == pytest.approx([0.0, 0.0], abs=1e-7)
    assert u[0, 0, 0] < 0.0 < u[0, 1, 0]  # both brake
    assert hard.sum() == 8  # 4 drone + 4 cow rows


# -- the small protocol --------------------------------------------------------------------------------
def test_never_breaks_its_minimum_distances(cbf_run):
    safety = SafetyConfig()
    assert cbf_run["finite"]
    assert cbf_run["min_dd"].min() >= safety.drone_distance
    assert cbf_run["min_dc"].min() >= safety.animal_distance
    assert cbf_run["max_nearest"].max() < 8.0  # no drone strays: the paper's episode end
    assert cbf_run["controller"].stats.solved > 0  # the filter did act
    assert cbf_run["inactive_command"] == 0.0


def test_never_breaks_its_minimum_distances_under_a_wild_nominal():
    """The filter alone keeps a random nominal, biased into the herd, clear of cows and drones."""

    class Wild(CBFController):
        def nominal(self, geo: StepGeometry) -> np.ndarray:
            rng = np.random.default_rng(int(self._recorded[0]) // 60)  # a new target every second
            towards = geo.herd_centre[:, None, :] - geo.pos
            target = rng.normal(size=geo.vel.shape) * 3.0 + towards
            target *= np.minimum(1.0, self.v_nominal / np.linalg.norm(target, axis=-1, keepdims=True))
            u = 5.0 * (target - geo.vel)
            u *= np.minimum(1.0, self.u_bound / np.maximum(np.linalg.norm(u, axis=-1, keepdims=True), 1e-9))
            return u * geo.mask[..., None]

    controller = Wild()
    record = _run(controller, 20.0, scenario_ids=np.arange(4), drone_counts=np.array([4, 8, 12, 12]))
    safety = SafetyConfig()
    assert controller.stats.solved > 0.2 * controller.stats.problems  # the nominal is unsafe often
    assert record["min_dd"].min() >= safety.drone_distance
    assert record["min_dc"].min() >= safety.animal_distance


def test_encircles_the_herd_and_converges(cbf_run):
    eff = cbf_run["effectiveness"].reshape(len(COUNTS), len(SCENARIOS))
    assert eff.mean() >= 90.0, eff
    assert (eff.mean(1) >= 80.0).all(), eff
    controller = cbf_run["controller"]
    window = controller._history.shape[-1]
    assert controller.converged.sum() >= 6  # most have settled round the herd within 30 s
    assert (controller.converged_step[controller.converged] >= window).all()  # never before a full window
    assert (controller.converged_step[~controller.converged] == -1).all()
    assert (controller.leader == -1).all()  # driving is off by default


def test_random_controller_scores_clearly_worse_on_the_same_scenarios(cbf_run, random_run):
    cbf, rnd = cbf_run["effectiveness"], random_run["effectiveness"]
    assert rnd.mean() <= cbf.mean() - 50.0, (cbf, rnd)
    assert (rnd <= cbf).all()


def test_driving_moves_the_herd_towards_the_target():
    world_config = WorldConfig(shield=OFF, env=EnvConfig(cattle=CattleConfig(count=8)))
    reset = {"scenario_ids": np.arange(2), "drone_counts": 6}
    end = {}
    for enabled in (False, True):
        controller = CBFController(CBFConfig(drive=DriveConfig(enabled=enabled, target=(0.0, 0.0))))
        record = _run(controller, 45.0, world_config, **reset)
        end[enabled] = np.linalg.norm(record["world"].cattle_pos.mean(1), axis=-1)
        assert record["min_dd"].min() >= SafetyConfig().drone_distance
        if enabled:
            assert (controller.leader >= 0).all()
    assert (end[True] < end[False] - 0.3).all(), end


def test_deterministic_and_batch_independent():
    """Same scenario, same commands: run to run, and alone or inside a bigger batch."""

    def commands(ids, counts, steps=120):
        world = HerdingWorld(WorldConfig(shield=OFF), len(ids), seed=0)
        world.reset(scenario_ids=ids, drone_counts=counts)
        controller = CBFController()
        controller.reset(world)
        out = []
        for _ in range(steps):
            out.append(controller.act(world))
            world.step(out[-1])
        return np.array(out)

    a = commands([5], [8])
    np.testing.assert_array_equal(a, commands([5], [8]))
    np.testing.assert_allclose(a[:, 0], commands([3, 5], [12, 8])[:, 1], atol=1e-12)


def test_world_with_other_drone_limits():
    """The controller takes its bounds and the time constant from the world's drones."""
    drone = dataclasses.replace(DroneConfig(), max_speed=1.5, time_constant=0.2, max_acceleration=3.0)
    world = HerdingWorld(WorldConfig(shield=OFF, env=EnvConfig(drone=drone)), 1)
    world.reset(scenario_ids=[0], drone_counts=6)
    controller = CBFController()
    controller.reset(world)
    top = 0.0
    for _ in range(300):
        command = controller.act(world)
        top = max(top, float(np.linalg.norm(command, axis=-1).max()))
        world.step(command)
    assert controller.tau == 0.2
    # The nominal keeps to the speed from which it can still brake at 2 m/s^2 within the 1.5 m/s bound.
    assert controller.v_nominal == pytest.approx(1.5 * np.cos(np.pi / 8) - 0.2 * 2.0)
    assert 0.9 * controller.v_nominal < top <= 1.5 + 1e-12
