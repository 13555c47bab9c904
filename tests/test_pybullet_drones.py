"""pybullet quadrotor backend: model file, flight fidelity (issue 3), interface, collisions, config, fit."""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pybullet
import pytest

from herdctl.config.hydra import compose
from herdctl.config.mapping import from_mapping
from herdctl.config.schema import DroneConfig, EnvConfig, PybulletConfig, WorldConfig, world_config
from herdctl.errors import ConfigError
from herdctl.world import HerdingWorld
from herdctl.world.backends import make_backend
from herdctl.world.drones import GRAVITY, OWN_STATE_FIELDS, KinematicDrones
from herdctl.world.pybullet import PybulletDrones, QuadrotorModel, fly, matrix_to_euler, quaternion_to_matrix

# The kinematic calibration is a tool (benchmarks/calibrate_kinematic.py), not part of the package.
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
from calibrate_kinematic import fit_kinematic_response  # noqa: E402

DT = 1.0 / 60.0
ALTITUDE = DroneConfig().altitude


def field(name: str) -> int:
    return OWN_STATE_FIELDS.index(name)


def backend(
    n_worlds: int = 1, n_slots: int = 4, attitude_hz: float = 120.0, **pybullet_kw: object
) -> PybulletDrones:
    config = PybulletConfig(attitude_hz=attitude_hz, **pybullet_kw)
    return PybulletDrones(DroneConfig(), n_worlds, n_slots, DT, 240.0, config)


def spread(n_worlds: int, n_slots: int, spacing: float = 5.0) -> np.ndarray:
    """Spawn positions ``(W, D, 2)`` on a line, far enough apart that drones never meet."""
    xy = np.zeros((n_worlds, n_slots, 2))
    xy[..., 0] = spacing * np.arange(n_slots)
    return xy


def record(drones: PybulletDrones, commands: np.ndarray) -> np.ndarray:
    """Own state ``(T, W, D, 10)`` after each of the commands ``(T, W, D, 2)``."""
    states = []
    for command in commands:
        drones.step(command)
        states.append(drones.own_state())
    return np.array(states)


# -- the model file ------------------------------------------------------------------------------------
def test_urdf_holds_the_crazyflie_facts_and_pybullet_loads_them_unchanged() -> None:
    model = QuadrotorModel.from_urdf()
    assert model.mass == pytest.approx(0.027)
    np.testing.assert_allclose(model.inertia, [1.4e-5, 1.4e-5, 2.17e-5])
    np.testing.assert_allclose(np.linalg.norm(model.rotor_xy, axis=1), 0.0397, rtol=1e-4)  # arm
    np.testing.assert_allclose(np.abs(model.rotor_xy[:, 0]), np.abs(model.rotor_xy[:, 1]))  # X layout
    assert model.rotor_spin[0] == model.rotor_spin[2] == -model.rotor_spin[1] == -model.rotor_spin[3]
    assert model.collision_radius > 0.0397  # the rotor discs sit inside the collision shape
    drones = backend(n_slots=1)
    drones.reset(np.array([0]), np.zeros((1, 1, 2)), np.ones((1, 1), dtype=bool))
    info = pybullet.getDynamicsInfo(int(drones.bodies[0, 0]), -1, physicsClientId=drones.clients[0])
    assert info[0] == pytest.approx(0.027)
    np.testing.assert_allclose(info[2], model.inertia, rtol=1e-9)  # not recomputed from the cylinder
    drones.close()


def test_wrench_of_equal_rotors_is_pure_thrust_and_the_mixer_turns_the_body_the_commanded_way() -> None:
    model = QuadrotorModel.from_urdf()
    cfg = PybulletConfig()
    wrench = model.wrench_matrix(cfg.thrust_coefficient, cfg.torque_coefficient)
    hover_rpm = math.sqrt(model.mass * GRAVITY / (4 * cfg.thrust_coefficient))
    thrust, tau_x, tau_y, tau_z = np.full(4, hover_rpm**2) @ wrench
    assert thrust == pytest.approx(model.mass * GRAVITY)
    assert abs(tau_x) < 1e-15 and abs(tau_y) < 1e-15 and abs(tau_z) < 1e-15
    for axis in range(3):  # a positive torque command on one axis gives a positive torque on that axis only
        command = np.zeros(3)
        command[axis] = 1000.0
        rpm = hover_rpm + cfg.pwm_to_rpm_scale * (model.mixer() @ command)
        torque = ((rpm**2) @ wrench)[1:]
        assert torque[axis] > 0
        assert np.all(np.abs(np.delete(torque, axis)) < 1e-3 * torque[axis])


def test_rotation_and_euler_conventions_match_pybullet() -> None:
    rng = np.random.default_rng(0)
    euler = rng.uniform([-1.2, -1.2, -3.1], [1.2, 1.2, 3.1], size=(20, 3))
    quaternions = np.array([pybullet.getQuaternionFromEuler(e) for e in euler])
    matrices = quaternion_to_matrix(quaternions)
    expected = np.array([np.reshape(pybullet.getMatrixFromQuaternion(q), (3, 3)) for q in quaternions])
    np.testing.assert_allclose(matrices, expected, atol=1e-12)
    np.testing.assert_allclose(matrix_to_euler(matrices), euler, atol=1e-9)


# -- fidelity (issue 3) --------------------------------------------------------------------------------
def test_hover_reaches_the_altitude_within_2_cm_in_2_s_and_drifts_under_5_cm_over_10_s() -> None:
    n = 12
    drones = backend(n_slots=n)
    start = np.where(np.arange(n) % 3 == 0, ALTITUDE, np.where(np.arange(n) % 3 == 1, 0.35, 0.55))
    drones.reset(np.array([0]), spread(1, n), np.ones((1, n), dtype=bool), altitude=start[None])
    states = record(drones, np.zeros((12 * 60, 1, n, 2)))
    altitude = states[:, 0, :, field("altitude")]  # (T, n)
    after_2s = altitude[2 * 60 - 1 :]
    assert np.abs(after_2s - ALTITUDE).max() < 0.02
    assert (after_2s.max(axis=0) - after_2s.min(axis=0)).max() < 0.05
    planar_drift = np.linalg.norm(drones.position[0] - spread(1, n)[0], axis=-1)
    assert planar_drift.max() < 0.05
    drones.close()


@pytest.mark.parametrize("attitude_hz", [120.0, 240.0])
def test_velocity_step_reaches_90_percent_in_1_s_overshoots_at_most_20_percent_and_settles(
    attitude_hz: float,
) -> None:
    headings = np.radians([0.0, 90.0, 225.0, -60.0])
    directions = np.stack([np.cos(headings), np.sin(headings)], axis=-1)  # (4, 2)
    drones = backend(n_slots=4, attitude_hz=attitude_hz)
    drones.reset(np.array([0]), spread(1, 4, spacing=10.0), np.ones((1, 4), dtype=bool))
    commands = np.broadcast_to(directions, (4 * 60, 1, 4, 2))  # 0 -> 1 m/s at t = 0
    states = record(drones, commands)
    along = (states[:, 0, :, 4:6] * directions).sum(-1)  # (T, 4) speed along the command
    t = np.arange(1, len(along) + 1) * DT
    reached = t[np.argmax(along >= 0.9, axis=0)]
    assert np.all(along.max(axis=0) >= 0.9) and reached.max() <= 1.0
    assert along.max() <= 1.2
    assert np.abs(along[t >= 2.0] - 1.0).max() <= 0.1
    assert np.abs(states[:, 0, :, field("altitude")] - ALTITUDE).max() < 0.02  # held through the step
    drones.close()


def test_yaw_stays_within_5_degrees_through_a_sequence_of_turns() -> None:
    n = 4
    drones = backend(n_slots=n)
    drones.reset(np.array([0]), spread(1, n, spacing=30.0), np.ones((1, n), dtype=bool))
    headings = np.radians([0, 90, 180, 270, 45, 225, 0, -90])
    segments = [np.stack([np.cos(h), np.sin(h)]) * 2.5 for h in headings]
    commands = np.concatenate([np.broadcast_to(s, (60, 1, n, 2)) for s in segments + segments[-1:]])
    commands = commands * np.linspace(0.4, 1.0, n)[None, None, :, None]  # a different speed per drone
    states = record(drones, commands)
    assert np.degrees(np.abs(states[..., field("yaw")])).max() < 5.0
    heading = np.arctan2(states[-1, 0, :, 5], states[-1, 0, :, 4])  # and they did turn: 2 s heading -y
    np.testing.assert_allclose(heading, -np.pi / 2, atol=0.05)
    drones.close()


def test_roll_and_pitch_have_the_signs_their_names_promise() -> None:
    """Accelerating towards +x pitches nose down (thrust towards +x, pitch > 0); towards +y rolls left
    (thrust towards +y, roll < 0): the same signs as the kinematic backend."""
    commands = np.zeros((30, 1, 4, 2))
    commands[:, 0, 0] = (1.0, 0.0)
    commands[:, 0, 1] = (-1.0, 0.0)
    commands[:, 0, 2] = (0.0, 1.0)
    commands[:, 0, 3] = (0.0, -1.0)
    drones = backend(n_slots=4)
    drones.reset(np.array([0]), spread(1, 4), np.ones((1, 4), dtype=bool))
    rigid = record(drones, commands)[:20, 0]  # (20, 4, 10) while accelerating
    kinematic = KinematicDrones(DroneConfig(), 1, 4, DT)
    kinematic.reset(np.array([0]), spread(1, 4), np.ones((1, 4), dtype=bool))
    point = np.array([(kinematic.step(c), kinematic.own_state()[0])[1] for c in commands[:20]])
    roll, pitch = field("roll"), field("pitch")
    tilt = np.radians(5.0)
    for states in (rigid, point):
        assert states[10, 0, pitch] > tilt and states[10, 1, pitch] < -tilt  # +x / -x
        assert states[10, 2, roll] < -tilt and states[10, 3, roll] > tilt  # +y / -y
        assert np.abs(states[:, :2, roll]).max() < 0.1 * np.abs(states[:, :2, pitch]).max()
        assert np.abs(states[:, 2:, pitch]).max() < 0.1 * np.abs(states[:, 2:, roll]).max()
    # The rates are the body's: tilting into +x starts with a positive pitch rate.
    assert rigid[1, 0, field("rate_pitch")] > 0 and rigid[1, 2, field("rate_roll")] < 0
    drones.close()


# -- the kinematic backend fitted to this closed loop ---------------------------------------------------
def test_kinematic_backend_stays_within_15_cm_rms_of_pybullet_over_10_s_of_turns() -> None:
    """Both backends with the default config, the same 10 s of commands with five turns, rotated and
    scaled per drone."""
    segments = [(0.0, 1.5, 2.0), (90.0, 1.5, 1.5), (180.0, 2.0, 2.0), (135.0, 1.0, 1.5), (45.0, 2.5, 1.5)]
    segments.append((-90.0, 1.5, 1.5))
    n = 6
    commands = []
    for heading, speed, seconds in segments:
        h = np.radians(heading + np.linspace(0.0, 300.0, n))  # (n,)
        velocity = speed * np.linspace(0.6, 1.0, n)[:, None] * np.stack([np.cos(h), np.sin(h)], axis=-1)
        commands.append(np.broadcast_to(velocity, (round(seconds / DT), n, 2)))
    commands = np.concatenate(commands)[:, None]  # (600, 1, n, 2)
    assert commands.shape[0] == 600
    start = spread(1, n, spacing=60.0)
    rigid = PybulletDrones.from_env(EnvConfig(backend="pybullet"), 1, n)
    rigid_pos, _ = fly(rigid, commands, start)
    rigid.close()
    point_pos, _ = fly(KinematicDrones(DroneConfig(), 1, n, DT), commands, start)
    rms = np.sqrt(((rigid_pos - point_pos) ** 2).sum(-1).mean(axis=0))  # (1, n), per drone
    assert rms.max() < 0.15
    # The old, unfitted response (0.3 s, 5 m/s^2) is measurably further off: the fit did something.
    unfitted = KinematicDrones(DroneConfig(time_constant=0.3, max_acceleration=5.0), 1, n, DT)
    unfitted_rms = np.sqrt(((rigid_pos - fly(unfitted, commands, start)[0]) ** 2).sum(-1).mean(axis=0))
    assert unfitted_rms.mean() > 1.5 * rms.mean()


def test_the_kinematic_defaults_are_what_the_fit_gives() -> None:
    """Guards the values written to DroneConfig and conf/env/default.yaml: change a gain, refit."""
    fit = fit_kinematic_response()
    assert fit.time_constant == pytest.approx(DroneConfig().time_constant, rel=0.01)
    assert fit.max_acceleration == pytest.approx(DroneConfig().max_acceleration, rel=0.01)
    assert fit.position_rms < 0.15


# -- the backend interface ------------------------------------------------------------------------------
def test_own_state_reads_the_bodies_and_inactive_slots_are_zero_and_absent() -> None:
    mask = np.zeros((2, 12), dtype=bool)
    mask[0, :4] = True
    mask[1, :] = True
    drones = backend(n_worlds=2, n_slots=12)
    drones.reset(np.array([0, 1]), spread(2, 12), mask)
    commands = np.full((2, 12, 2), 0.8)
    for _ in range(30):
        drones.step(commands)
    for world in range(2):
        assert pybullet.getNumBodies(physicsClientId=drones.clients[world]) == mask[world].sum() + 1  # floor
    np.testing.assert_array_equal(drones.bodies >= 0, mask)
    state = drones.own_state()
    assert state.shape == (2, 12, len(OWN_STATE_FIELDS))
    assert np.all(state[~mask] == 0) and np.all(drones.position[~mask] == 0)
    body, client = int(drones.bodies[1, 5]), drones.clients[1]
    (x, y, z), quaternion = pybullet.getBasePositionAndOrientation(body, physicsClientId=client)
    linear, angular = pybullet.getBaseVelocity(body, physicsClientId=client)
    np.testing.assert_allclose(drones.position[1, 5], (x, y))
    np.testing.assert_allclose(state[1, 5, field("altitude")], z)
    np.testing.assert_allclose(state[1, 5, 1:4], pybullet.getEulerFromQuaternion(quaternion), atol=1e-9)
    np.testing.assert_allclose(state[1, 5, 4:7], linear)
    rotation = np.reshape(pybullet.getMatrixFromQuaternion(quaternion), (3, 3))
    np.testing.assert_allclose(state[1, 5, 7:10], rotation.T @ np.array(angular), atol=1e-12)
    assert np.all(np.linalg.norm(drones.velocity[mask], axis=-1) > 0.5)
    drones.close()


def test_commands_to_inactive_slots_change_nothing() -> None:
    mask = np.zeros((1, 6), dtype=bool)
    mask[0, :4] = True
    rng = np.random.default_rng(1)
    commands = rng.uniform(-2.0, 2.0, size=(40, 1, 6, 2))
    noisy = commands.copy()
    noisy[:, :, 4:] = rng.uniform(-9.0, 9.0, size=(40, 1, 2, 2))
    runs = []
    for sequence in (commands, noisy):
        drones = backend(n_slots=6)
        drones.reset(np.array([0]), spread(1, 6), mask)
        runs.append(record(drones, sequence))
        drones.close()
    np.testing.assert_array_equal(runs[0], runs[1])


def test_worlds_are_independent_and_runs_repeat_bit_for_bit() -> None:
    rng = np.random.default_rng(2)
    commands = rng.uniform(-2.5, 2.5, size=(60, 2, 4, 2))
    pair = backend(n_worlds=2, n_slots=4)
    pair.reset(np.array([0, 1]), spread(2, 4), np.ones((2, 4), dtype=bool))
    both = record(pair, commands)
    # The second world's state does not depend on the first world: it equals a world of its own.
    alone = backend(n_worlds=1, n_slots=4)
    alone.reset(np.array([0]), spread(1, 4), np.ones((1, 4), dtype=bool))
    np.testing.assert_array_equal(record(alone, commands[:, 1:]), both[:, 1:])
    # A reset starts a world afresh: the episode repeats exactly after another episode.
    pair.reset(np.array([1]), spread(1, 4), np.ones((1, 4), dtype=bool))
    np.testing.assert_array_equal(record(pair, commands)[:, 1], both[:, 1])
    assert not np.array_equal(both[:, 0], both[:, 1])  # and the two worlds did fly differently
    for drones in (pair, alone):
        drones.close()


def test_collisions_are_reported_from_contact_points_and_from_distances() -> None:
    xy = np.array([[[0.0, 0.0], [0.1, 0.0], [5.0, 0.0], [5.15, 0.0], [10.0, 0.0], [10.05, 0.0]]])
    mask = np.array([[True, True, True, True, True, False]])  # slot 5 overlaps slot 4 but does not fly
    drones = backend(n_slots=6)
    drones.reset(np.array([0]), xy, mask)
    drones.step(np.zeros((1, 6, 2)))
    hits = drones.collisions()
    assert hits.min_distance == pytest.approx(0.2)
    touching = np.zeros((1, 6, 6), dtype=bool)
    touching[0, 0, 1] = touching[0, 1, 0] = True  # 0.1 m apart: the 0.0627 m cylinders overlap
    close = touching.copy()
    close[0, 2, 3] = close[0, 3, 2] = True  # 0.15 m apart: within 0.2 m but not touching
    np.testing.assert_array_equal(hits.contact, touching)
    np.testing.assert_array_equal(hits.proximity, close)
    np.testing.assert_array_equal(hits.any_contact, [True])
    assert not drones.collisions(min_distance=0.05).proximity.any()
    # Once apart, both views clear.
    drones.reset(np.array([0]), spread(1, 6), mask)
    drones.step(np.zeros((1, 6, 2)))
    assert not drones.collisions().any_contact.any() and not drones.collisions().any_proximity.any()
    drones.close()


def test_a_falling_drone_lands_on_the_floor_and_the_floor_is_no_drone() -> None:
    drones = backend(n_slots=2)
    drones.reset(np.array([0]), spread(1, 2), np.ones((1, 2), dtype=bool), altitude=0.4)
    body = int(drones.bodies[0, 0])
    pybullet.resetBaseVelocity(body, (0.0, 0.0, -6.0), (0.0, 0.0, 0.0), physicsClientId=drones.clients[0])
    drones._read_state()  # the knock is outside the control loop: let the backend see it
    heights = []
    for _ in range(3 * 60):
        drones.step(np.zeros((1, 2, 2)))
        heights.append(drones.position_3d[0, 0, 2])
        assert not drones.collisions().any_contact.any()
    # It hit the floor at about 5 m/s and stopped there (pybullet lets a fast impact dip a couple of cm
    # before it pushes the body out; with no floor it would be half a metre under by now) ...
    assert -0.03 < min(heights) < 0.02
    assert heights[-1] == pytest.approx(ALTITUDE, abs=0.02)  # ... then climbed back to its altitude.
    drones.close()


def test_make_backend_and_the_world_run_on_pybullet() -> None:
    env = EnvConfig(backend="pybullet")
    drones = make_backend(env, 2, 12)
    assert isinstance(drones, PybulletDrones)
    assert (drones.physics_substeps, drones.attitude_substeps, len(drones.clients)) == (4, 2, 2)
    drones.close()
    world = HerdingWorld(WorldConfig(env=env), n_worlds=2, seed=3)
    world.reset(drone_counts=np.array([4, 12]))
    start = world.drone_pos.copy()
    command = np.zeros((2, 12, 2))
    command[..., 0] = 1.0
    for _ in range(60):
        world.step(command)
    moved = world.drone_pos[..., 0] - start[..., 0]
    assert np.all(moved[world.drone_mask] > 0.5) and np.all(moved[~world.drone_mask] == 0)
    np.testing.assert_allclose(world.own_state()[world.drone_mask][:, 0], ALTITUDE, atol=0.02)
    clients = list(world.drones.clients)
    world.close()
    assert not any(pybullet.isConnected(c) for c in clients)


def test_close_disconnects_every_client_and_can_be_repeated() -> None:
    drones = backend(n_worlds=3, n_slots=2)
    clients = list(drones.clients)
    assert all(pybullet.isConnected(c) for c in clients)
    drones.close()
    drones.close()
    assert not any(pybullet.isConnected(c) for c in clients)


# -- configuration ---------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("overrides", "message"),
    [
        (
            {"backend": "pybullet", "physics_hz": 250.0},
            r"env\.physics_hz=250\.0 .*allowed a whole multiple of env\.control_hz \(60 Hz\), e\.g\. 240 Hz",
        ),
        (
            {"backend": "pybullet", "control_hz": 50.0},
            r"env\.physics_hz=240\.0 .*whole multiple of env\.control_hz \(50 Hz\)",
        ),
        (
            {"backend": "pybullet", "pybullet": {"attitude_hz": 80.0}},
            r"env\.pybullet\.attitude_hz=80\.0 .*multiple of env\.control_hz \(60 Hz\) that divides",
        ),
        ({"pybullet": {"velocity_gain": [0.2, -0.1, 0.5]}}, r"env\.pybullet\.velocity_gain\[y\]=-0\.1"),
        ({"pybullet": {"max_tilt": 95.0}}, r"env\.pybullet\.max_tilt=95\.0 .*\(0, 90\) deg"),
        ({"pybullet": {"pwm_max": 100.0}}, r"env\.pybullet\.pwm_max=100\.0 .*> pwm_min"),
    ],
)
def test_bad_rates_and_gains_are_config_errors_naming_key_value_and_range(
    overrides: dict[str, object], message: str
) -> None:
    env = from_mapping(EnvConfig, overrides, "env")
    with pytest.raises(ConfigError, match=message):
        env.validate()


def test_the_physics_rate_binds_only_the_pybullet_backend() -> None:
    EnvConfig(backend="kinematic", control_hz=50.0).validate()  # 240 / 50 is not whole; kinematic ignores it
    with pytest.raises(ConfigError, match=r"env\.physics_hz=200\.0"):
        PybulletDrones(DroneConfig(), 1, 2, DT, 200.0)
    with pytest.raises(ConfigError, match="unknown key env.pybullet.gian"):
        from_mapping(EnvConfig, {"pybullet": {"gian": 1.0}}, "env")


def test_gui_without_a_display_is_a_config_error(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("DISPLAY", raising=False)
    with pytest.raises(ConfigError, match=r"env\.pybullet\.gui=True needs a display"):
        backend(gui=True)


def test_the_pybullet_backend_steps_physics_four_times_a_control_step() -> None:
    env = world_config(compose(["env.backend=pybullet"])).env
    assert (env.physics_hz, env.physics_substeps) == (240.0, 4)
