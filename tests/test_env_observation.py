"""The observation (paper eq. 8) on hand-placed scenes, the action mapping and buffer, the global state."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from herdctl.config.defaults import preset_config
from herdctl.config.schema import DronesConfig, WorldConfig
from herdctl.env import HerdingEnvConfig, HerdingEnvCore, ObservationConfig, TaskConfig
from herdctl.env.layout import observation_layout

# Paper eq. (8) as the obs=default preset has it (the default config picks obs=velocity).
EQ8 = preset_config(ObservationConfig, "obs", "obs/default")

SLOTS = 6


def _core(obs: ObservationConfig | None = None) -> HerdingEnvCore:
    drones = DronesConfig(min=3, max=SLOTS)
    config = HerdingEnvConfig(
        world=WorldConfig(drones=drones), obs=obs or EQ8, task=TaskConfig(drones=drones)
    )
    return HerdingEnvCore(config, 2, seed=0)


def _scene(drones: list[tuple[float, float]], cows: np.ndarray):
    xy = np.zeros((1, SLOTS, 2))
    xy[0, : len(drones)] = drones
    mask = np.zeros((1, SLOTS), bool)
    mask[0, : len(drones)] = True
    return xy, mask, cows.reshape(1, -1, 2)


def _cows() -> np.ndarray:
    cows = np.stack(np.meshgrid(np.arange(4.0), np.arange(4.0)), -1).reshape(16, 2) * 1.5 + [5.0, 5.0]
    cows[15] = [30.0, 0.0]  # beyond cattle_range (20 m): clipped to the unit disc
    return cows


def test_default_layout_is_eq8_plus_flags():
    lay = observation_layout(EQ8, WorldConfig())
    assert lay.names == (
        "own_state",
        "neighbour_xy",
        "neighbour_flag",
        "cattle_xy",
        "action_buffer",
        "active",
    )
    assert [(s.offset, s.length) for s in lay] == [(0, 10), (10, 8), (18, 4), (22, 32), (54, 18), (72, 1)]
    assert lay.size == 10 + 4 * 2 + 4 + 16 * 2 + 9 * 2 + 1
    plain = observation_layout(
        dataclasses.replace(EQ8, neighbour_flags=False, active_flag=False), WorldConfig()
    )
    assert plain.size == 10 + 4 * 2 + 16 * 2 + 9 * 2  # exactly eq. (8)
    with pytest.raises(KeyError, match="neighbour_flag"):
        plain["neighbour_flag"]


def test_neighbours_nearest_first_with_padding():
    core = _core()
    lay = core.layout
    drones = [(0.0, 0.0), (1.0, 0.0), (0.0, 2.0), (-3.0, 0.0), (0.0, -4.0)]
    obs = core.reset_scene(*_scene(drones, _cows()), worlds=np.array([0]))[0]
    # Drone 0 sees the others nearest first, over the 8 m drone range.
    np.testing.assert_allclose(
        lay["neighbour_xy"].of(obs[0]), np.array([1, 0, 0, 2, -3, 0, 0, -4]) / 8.0, atol=1e-7
    )
    np.testing.assert_array_equal(lay["neighbour_flag"].of(obs[0]), [1, 1, 1, 1])
    # Drone 1 at (1, 0): drone 0 (1 m), drone 2 (sqrt 5), drone 3 (4 m), drone 4 (sqrt 17).
    np.testing.assert_allclose(
        lay["neighbour_xy"].of(obs[1]), np.array([-1, 0, -1, 2, -4, 0, -1, -4]) / 8.0, atol=1e-7
    )
    # Three drones: two neighbours each, the other two slots zero with flag 0.
    obs = core.reset_scene(*_scene(drones[:3], _cows()), worlds=np.array([0]))[0]
    np.testing.assert_allclose(lay["neighbour_xy"].of(obs[0]), np.array([1, 0, 0, 2, 0, 0, 0, 0]) / 8.0)
    np.testing.assert_array_equal(lay["neighbour_flag"].of(obs[0]), [1, 1, 0, 0])
    # Padded slots: all zeros, the active flag included; flying drones carry flag 1.
    assert not obs[3:].any()
    np.testing.assert_array_equal(lay["active"].of(obs)[:, 0], [1, 1, 1, 0, 0, 0])


def test_far_neighbour_keeps_its_direction_on_the_unit_disc():
    core = _core()
    obs = core.reset_scene(*_scene([(0.0, 0.0), (0.0, 16.0), (12.0, 0.0)], _cows()), worlds=np.array([0]))[0]
    np.testing.assert_allclose(core.layout["neighbour_xy"].of(obs[0])[:4], [1.0, 0.0, 0.0, 1.0], atol=1e-7)


def test_cow_vectors_nearest_first():
    core = _core()
    cows = _cows()
    drones = [(0.0, 0.0), (10.0, 10.0), (-1.0, 0.0)]
    obs = core.reset_scene(*_scene(drones, cows), worlds=np.array([0]))[0]
    for i, p in enumerate(drones):
        rel = cows - np.array(p)
        dist = np.hypot(rel[:, 0], rel[:, 1])
        order = np.argsort(dist, kind="stable")
        expected = rel[order] / np.maximum(dist[order], 20.0)[:, None]
        np.testing.assert_allclose(core.layout["cattle_xy"].of(obs[i]).reshape(16, 2), expected, atol=1e-6)
    # The far cow (30, 0) is last for drone 0 and points along +x with length 1.
    np.testing.assert_allclose(core.layout["cattle_xy"].of(obs[0])[-2:], [1.0, 0.0], atol=1e-7)


def test_nearby_cattle_keeps_the_nearest():
    core = _core(dataclasses.replace(EQ8, nearby_cattle=3))
    obs = core.reset_scene(*_scene([(0.0, 0.0), (1.0, 0.0), (2.0, 0.0)], _cows()), worlds=np.array([0]))[0]
    block = core.layout["cattle_xy"].of(obs[0]).reshape(3, 2) * 20.0
    np.testing.assert_allclose(block, [(5.0, 5.0), (6.5, 5.0), (5.0, 6.5)], atol=1e-5)


def test_own_state_normalised_at_rest():
    core = _core()
    obs = core.reset_scene(*_scene([(0.0, 0.0), (1.0, 0.0), (2.0, 0.0)], _cows()), worlds=np.array([0]))[0]
    assert not core.layout["own_state"].of(obs[:3]).any()  # at the target altitude, level, at rest


def test_action_mapping_and_buffer_shift():
    core = _core()
    core.reset_scene(*_scene([(0.0, 0.0), (2.0, 0.0), (0.0, 2.0)], _cows()), worlds=np.array([0]))
    core.reset_scene(*_scene([(0.0, 0.0), (2.0, 0.0), (0.0, 2.0)], _cows()), worlds=np.array([1]))
    buf = core.layout["action_buffer"]
    a1 = np.zeros((2, SLOTS, 2))
    a1[:, 0] = [0.5, -0.25]
    a1[:, 1] = [3.0, 0.0]  # clipped to [-1, 1]
    a1[:, 2] = [1.0, 1.0]  # onto the unit disc
    a1[:, 4] = [1.0, 1.0]  # padded slot: ignored
    obs = core.step(a1).obs
    s = 1 / np.sqrt(2)
    np.testing.assert_allclose(buf.of(obs[0, 0])[:4], [0.5, -0.25, 0, 0])
    np.testing.assert_allclose(buf.of(obs[0, 1])[:2], [1.0, 0.0])
    np.testing.assert_allclose(buf.of(obs[0, 2])[:2], [s, s], atol=1e-7)
    assert not obs[0, 4].any()
    a2 = np.zeros((2, SLOTS, 2))
    a2[:, 0] = [-1.0, 0.0]
    obs = core.step(a2).obs
    np.testing.assert_allclose(buf.of(obs[0, 0])[:6], [-1.0, 0.0, 0.5, -0.25, 0.0, 0.0])
    # Nine past actions (0.15 s at 60 Hz): after nine steps the first is the oldest, after ten it is gone.
    assert buf.length == 18
    for _ in range(7):
        obs = core.step(np.zeros((2, SLOTS, 2))).obs
    np.testing.assert_allclose(buf.of(obs[0, 0])[-4:], [-1.0, 0.0, 0.5, -0.25])
    obs = core.step(np.zeros((2, SLOTS, 2))).obs
    np.testing.assert_allclose(buf.of(obs[0, 0])[-2:], [-1.0, 0.0])


def test_full_action_flies_at_top_speed():
    core = _core()
    core.reset_scene(*_scene([(0.0, 0.0), (2.0, 0.0), (0.0, 2.0)], _cows()), worlds=np.array([0]))
    core.reset_scene(*_scene([(0.0, 0.0), (2.0, 0.0), (0.0, 2.0)], _cows()), worlds=np.array([1]))
    action = np.zeros((2, SLOTS, 2))
    action[:, :3] = [0.0, -1.0]
    for _ in range(120):
        result = core.step(action)
    np.testing.assert_allclose(core.world.drone_vel[0, :3], [[0.0, -2.5]] * 3, atol=1e-2)
    vel = core.layout["own_state"].of(result.obs[0, :3])[:, 4:7]
    np.testing.assert_allclose(vel, [[0.0, -1.0, 0.0]] * 3, atol=1e-2)


def test_global_state_is_apart_from_the_observation():
    core = _core()
    drones = [(0.0, 0.0), (1.0, 0.0), (0.0, 2.0)]
    core.reset_scene(*_scene(drones, _cows()), worlds=np.array([0]))
    assert core.state_size != core.obs_size
    before_obs = core.observe().copy()
    before_state = core.global_state()
    # Cow velocities are in the global state only: changing them leaves every observation as it was.
    core.world.cattle_vel[0] = 0.1
    np.testing.assert_array_equal(core.observe(), before_obs)
    after_state = core.global_state()
    lay = core.state_layout
    np.testing.assert_allclose(lay["cattle_velocity"].of(after_state[0]), 0.5, rtol=1e-6)
    np.testing.assert_array_equal(lay["drone_xy"].of(after_state[0]), lay["drone_xy"].of(before_state[0]))
    herd = _cows().mean(0)
    expected = (np.array(drones) - herd) / np.maximum(np.hypot(*(np.array(drones) - herd).T), 20.0)[:, None]
    np.testing.assert_allclose(lay["drone_xy"].of(after_state[0])[:6], expected.reshape(-1), atol=1e-6)
    assert not lay["drone_xy"].of(after_state[0])[6:].any()  # padded slots
    np.testing.assert_array_equal(lay["drone_active"].of(after_state[0]), [1, 1, 1, 0, 0, 0])
    assert lay["time_left"].of(after_state[0])[0] == 1.0


def test_layout_follows_the_config():
    obs = dataclasses.replace(EQ8, neighbour_drones=2, action_buffer_seconds=0.0)
    core = _core(obs)
    assert "action_buffer" not in core.layout
    assert core.layout["neighbour_xy"].length == 4
    assert core.obs.shape == (2, SLOTS, 10 + 4 + 2 + 32 + 1)


def test_neighbour_velocity_is_relative_and_follows_the_neighbour_order():
    core = _core(dataclasses.replace(EQ8, neighbour_velocity=True))
    lay = core.layout
    assert lay.names.index("neighbour_velocity") == lay.names.index("neighbour_flag") + 1
    assert lay.size == observation_layout(EQ8, WorldConfig()).size + 2 * 4
    drones = [(0.0, 0.0), (1.0, 0.0), (0.0, 3.0)]
    core.reset_scene(*_scene(drones, _cows()), worlds=np.array([0]))
    core.reset_scene(*_scene(drones, _cows()), worlds=np.array([1]))
    action = np.zeros((2, SLOTS, 2))
    action[:, 1] = [0.0, 1.0]  # drone 1 climbs in y, drone 2 flies in -x
    action[:, 2] = [-1.0, 0.0]
    for _ in range(10):
        obs = core.step(action).obs[0]
    vel = core.world.drone_vel[0]
    assert np.abs(vel[1]).max() > 0.1 and np.abs(vel[0]).max() < 1e-12
    # Drone 0's neighbours, nearest first: drone 1 (1 m), drone 2 (3 m); then two absent slots.
    expected = np.concatenate([vel[1] - vel[0], vel[2] - vel[0], [0, 0, 0, 0]]) / (2 * 2.5)
    np.testing.assert_allclose(lay["neighbour_velocity"].of(obs[0]), expected, atol=1e-6)
    # Drone 2 sees drone 0 at 3 m ... and drone 1 at sqrt(10) m.
    expected = np.concatenate([vel[0] - vel[2], vel[1] - vel[2], [0, 0, 0, 0]]) / (2 * 2.5)
    np.testing.assert_allclose(lay["neighbour_velocity"].of(obs[2]), expected, atol=1e-6)
    assert np.abs(lay["neighbour_velocity"].of(obs)).max() <= 1.0


VELOCITY = preset_config(ObservationConfig, "obs", "obs/velocity")


@pytest.mark.parametrize(
    "obs",
    [
        EQ8,
        VELOCITY,
        dataclasses.replace(VELOCITY, neighbour_drones=8, nearby_cattle=5, active_flag=False),
        dataclasses.replace(EQ8, neighbour_flags=False, action_buffer_seconds=0.0),
        dataclasses.replace(VELOCITY, neighbour_drones=0),
        dataclasses.replace(EQ8, goal=True),
    ],
    ids=["eq8", "velocity", "more-neighbours", "no-flags-no-buffer", "no-neighbours", "goal"],
)
def test_compiled_writer_is_write_numpy_bit_for_bit(obs: ObservationConfig) -> None:
    from herdctl.env.observation import ObservationBuilder, geometry

    rng = np.random.default_rng(obs.neighbour_drones)
    for worlds, slots, cows in ((1, 1, 3), (1, 24, 40), (3, 6, 16), (5, 12, 9)):
        world = WorldConfig(drones=DronesConfig(min=1, max=slots))
        world = dataclasses.replace(
            world,
            env=dataclasses.replace(world.env, cattle=dataclasses.replace(world.env.cattle, count=cows)),
        )
        builder = ObservationBuilder(observation_layout(obs, world), obs, world)
        count = rng.integers(1, slots + 1, worlds)
        mask = np.arange(slots)[None] < count[:, None]
        pos = rng.normal(0.0, 8.0, (worlds, slots, 2))
        pos[:, -1] = pos[:, 0]  # coincident drones (or the one drone with itself)
        cattle = rng.normal(0.0, 15.0, (worlds, cows, 2))  # some past cattle_range
        geo = geometry(pos, mask, cattle, max(obs.neighbour_drones, 1), obs.cattle_slots(world))
        own = rng.normal(0.0, 2.0, (worlds, slots, 10)) * mask[..., None]  # some past the clip
        buffer = rng.uniform(-1.0, 1.0, (worlds, slots, obs.action_buffer_steps(world), 2))
        size = builder.layout.size
        got = np.full((worlds, slots, size), np.nan, dtype=np.float32)
        expected = np.full((worlds, slots, size), np.nan, dtype=np.float32)
        goal = rng.normal(0.0, 20.0, (worlds, slots, 2)) if obs.goal else None  # some past cattle_range
        builder.write(got, own, geo, buffer, mask, goal_dxy=goal)
        builder.write_numpy(expected, own, geo, buffer, mask, goal_dxy=goal)
        assert got.tobytes() == expected.tobytes()
        assert not np.isnan(got).any()  # every slice written, the goal's too
