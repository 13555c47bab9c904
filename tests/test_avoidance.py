"""Onboard collision avoidance (env.avoidance): the barrier on velocity commands, alone and in the world."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from herdctl.config import AvoidanceConfig, DronesConfig, WorldConfig
from herdctl.errors import ConfigError
from herdctl.world import HerdingWorld
from herdctl.world.avoidance import avoid_collisions

ON = AvoidanceConfig(enabled=True)


def _pair(distance: float, command: tuple[tuple[float, float], ...], velocity=None):
    pos = np.array([[[0.0, 0.0], [distance, 0.0]]])
    vel = np.zeros((1, 2, 2)) if velocity is None else np.array([velocity], dtype=float)
    return np.array([command], dtype=float), pos, vel, np.ones((1, 2), bool)


def test_commands_that_keep_the_margin_pass_unchanged():
    cmd, pos, vel, mask = _pair(2.0, ((1.0, 0.5), (0.5, 0.0)))  # drone 0 closes at 1 m/s, allowed 2.8
    np.testing.assert_array_equal(avoid_collisions(cmd, pos, vel, mask, ON, 2.5), cmd)
    far, pos, vel, mask = _pair(5.0, ((2.5, 0.0), (-2.5, 0.0)))  # beyond the sensing range
    np.testing.assert_array_equal(avoid_collisions(far, pos, vel, mask, ON, 2.5), far)
    apart, pos, vel, mask = _pair(0.3, ((-2.0, 0.0), (2.0, 0.0)))  # opening the gap is always allowed
    np.testing.assert_array_equal(avoid_collisions(apart, pos, vel, mask, ON, 2.5), apart)


def test_closing_speed_is_cut_to_the_barrier_and_sideways_motion_kept():
    cmd, pos, vel, mask = _pair(1.0, ((2.0, 1.0), (0.0, 0.0)))
    out = avoid_collisions(cmd, pos, vel, mask, ON, 2.5)
    allowed = ON.gain * (1.0 - ON.safe_distance)  # 0.8 m/s towards the other drone
    assert out[0, 0, 0] == pytest.approx(allowed)
    assert out[0, 0, 1] == pytest.approx(1.0)  # the sideways part is not the barrier's business
    np.testing.assert_array_equal(out[0, 1], [0.0, 0.0])
    # Below the safe distance a drone must back off, both of them (each senses the other) ...
    inside, pos, vel, mask = _pair(0.4, ((0.0, 0.0), (0.0, 0.0)))
    out = avoid_collisions(inside, pos, vel, mask, ON, 2.5)
    np.testing.assert_allclose(out[0, :, 0], [-0.4, 0.4])  # gain x (0.4 - 0.6) m, away from each other
    # ... unless the neighbour is leaving already: its speed along n adds to the allowance.
    follow, pos, vel, mask = _pair(0.4, ((1.0, 0.0), (1.0, 0.0)), velocity=((0.0, 0.0), (1.0, 0.0)))
    out = avoid_collisions(follow, pos, vel, mask, ON, 2.5)
    assert out[0, 0, 0] == pytest.approx(ON.gain * (0.4 - ON.safe_distance) + 1.0)


def test_padded_slots_are_neither_moved_nor_obstacles():
    cmd = np.array([[[2.0, 0.0], [1.0, 1.0], [0.0, 0.0]]])
    pos = np.array([[[0.0, 0.0], [0.3, 0.0], [5.0, 5.0]]])
    mask = np.array([[True, False, True]])
    out = avoid_collisions(cmd, pos, np.zeros_like(pos), mask, ON, 2.5)
    np.testing.assert_array_equal(out[0, 0], [2.0, 0.0])  # the padded slot at 0.3 m is no obstacle
    np.testing.assert_array_equal(out[0, 1], [0.0, 0.0])


def _world(enabled: bool, n: int = 8, worlds: int = 16) -> HerdingWorld:
    base = WorldConfig(drones=DronesConfig(min=n, max=n))
    env = dataclasses.replace(base.env, avoidance=dataclasses.replace(base.env.avoidance, enabled=enabled))
    world = HerdingWorld(dataclasses.replace(base, env=env), worlds, seed=0)
    world.reset(drone_counts=n)
    return world


def _closest_while_crushing(world: HerdingWorld, steps: int) -> np.ndarray:
    """Every drone flies at top speed at the drones' centroid, with random kicks; the closest approach."""
    rng = np.random.default_rng(0)
    closest = np.full(world.n_worlds, np.inf)
    kick = np.zeros_like(world.drone_pos)
    for step in range(steps):
        to_centre = world.drone_pos.mean(1, keepdims=True) - world.drone_pos
        norm = np.maximum(np.linalg.norm(to_centre, axis=-1, keepdims=True), 1e-9)
        if step % 60 == 0:
            kick = rng.uniform(-2.5, 2.5, kick.shape)
        world.step(2.5 * to_centre / norm + kick)
        p = world.drone_pos
        d = np.linalg.norm(p[:, :, None] - p[:, None], axis=-1) + 1e9 * np.eye(p.shape[1])
        closest = np.minimum(closest, d.min((1, 2)))
    return closest


def test_drones_driven_into_each_other_collide_without_it_and_not_with_it():
    assert (_closest_while_crushing(_world(False), 300) < 0.2).all()
    with_it = _closest_while_crushing(_world(True), 300)
    assert (with_it > 0.2).all() and with_it.min() > 0.35


def test_bad_avoidance_values_name_their_key():
    with pytest.raises(ConfigError, match=r"env\.avoidance\.sensing_range=0\.5 is out of range"):
        dataclasses.replace(WorldConfig().env, avoidance=AvoidanceConfig(sensing_range=0.5)).validate()
    with pytest.raises(ConfigError, match=r"env\.avoidance\.passes"):
        dataclasses.replace(WorldConfig().env, avoidance=AvoidanceConfig(passes=0)).validate()
