"""Kinematic drone backend: first-order response, bounds, own state, mask."""

from __future__ import annotations

import numpy as np

from herdctl.config.schema import DroneConfig
from herdctl.world.drones import OWN_STATE_FIELDS, KinematicDrones

DT = 1.0 / 60.0


def make(n_worlds: int = 1, n_slots: int = 3, **kw: float) -> KinematicDrones:
    drones = KinematicDrones(DroneConfig(**kw), n_worlds, n_slots, DT)
    mask = np.zeros((n_worlds, n_slots), dtype=bool)
    mask[:, :2] = True
    drones.reset(np.arange(n_worlds), np.zeros((n_worlds, n_slots, 2)), mask)
    return drones


def field(name: str) -> int:
    return OWN_STATE_FIELDS.index(name)


def test_velocity_follows_a_first_order_response_with_bounded_acceleration() -> None:
    cfg = DroneConfig()
    drones = make()
    cmd = np.zeros((1, 3, 2))
    cmd[0, :, 0] = 1.0
    speeds = []
    for _ in range(180):
        before = drones.velocity.copy()
        drones.step(cmd)
        accel = np.linalg.norm(drones.velocity - before, axis=-1) / DT
        assert accel.max() <= cfg.max_acceleration + 1e-9
        speeds.append(drones.velocity[0, 0, 0])
    speeds = np.array(speeds)
    assert np.all(np.diff(speeds) >= -1e-12)  # monotone, no overshoot
    assert speeds[-1] > 0.99
    assert speeds.max() <= 1.0 + 1e-12
    assert drones.position[0, 0, 0] > 1.5  # it moved along +x


def test_commands_are_capped_at_top_speed_and_inactive_slots_stay_still() -> None:
    drones = make(max_speed=2.5)
    cmd = np.full((1, 3, 2), 10.0)
    for _ in range(600):
        drones.step(cmd)
    speed = np.linalg.norm(drones.velocity, axis=-1)
    np.testing.assert_allclose(speed[0, :2], 2.5, rtol=1e-6)
    assert speed[0, 2] == 0.0 and np.all(drones.position[0, 2] == 0.0)
    assert np.all(drones.own_state()[0, 2] == 0.0)


def test_own_state_tilts_like_a_quadrotor() -> None:
    drones = make()
    cmd = np.zeros((1, 3, 2))
    cmd[0, 0] = [2.0, 0.0]  # accelerate along +x: pitch forward
    cmd[0, 1] = [0.0, 2.0]  # accelerate along +y: roll negative (thrust tilted to +y)
    drones.step(cmd)
    state = drones.own_state()
    assert state.shape == (1, 3, 10)
    assert state[0, 0, field("pitch")] > 0 and abs(state[0, 0, field("roll")]) < 1e-12
    assert state[0, 1, field("roll")] < 0 and abs(state[0, 1, field("pitch")]) < 1e-12
    assert state[0, 0, field("rate_pitch")] > 0
    np.testing.assert_allclose(state[0, :2, field("altitude")], 0.45)
    assert state[0, 0, field("vel_x")] > 0 and state[0, 1, field("vel_y")] > 0
    np.testing.assert_allclose(state[0, :2, field("yaw")], 0.0)
    # Once the velocity settles the tilt returns to level.
    for _ in range(300):
        drones.step(cmd)
    np.testing.assert_allclose(drones.own_state()[0, :2, 1:3], 0.0, atol=1e-6)


def test_reset_touches_only_the_given_worlds() -> None:
    drones = make(n_worlds=2)
    drones.step(np.ones((2, 3, 2)))
    moved = drones.position.copy()
    drones.reset(np.array([1]), np.full((1, 3, 2), 5.0), np.array([[True, True, True]]))
    np.testing.assert_array_equal(drones.position[0], moved[0])
    np.testing.assert_array_equal(drones.position[1], 5.0)
    assert drones.mask[1].all() and drones.mask[0].sum() == 2
