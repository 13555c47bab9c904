"""An environment's episodes in progress, captured and restored (checkpoints): the worlds go on exactly as
if never stopped, in any number of processes; a backend whose state lives in a physics engine says so."""

from __future__ import annotations

import numpy as np
import pytest

from herdctl.config.hydra import compose
from herdctl.env import HerdingEnvCore, HerdingVecEnv, env_config
from herdctl.world.drones import StateNotRestorable

CONFIG = ["+experiment=smoke", "termination.episode_seconds=1.0"]  # short episodes: some end and reset


@pytest.fixture
def envs():
    made: list[HerdingVecEnv] = []

    def make(processes: int) -> HerdingVecEnv:
        env = HerdingVecEnv(
            env_config(compose(CONFIG)), 5, seed=3, global_state_in_obs=True, processes=processes
        )
        made.append(env)
        return env

    yield make
    for env in made:
        env.close()


@pytest.mark.parametrize(("saved_in", "restored_in"), [(2, 1), (1, 3), (2, 2)])
def test_a_restored_env_steps_on_bit_for_bit(envs, saved_in: int, restored_in: int) -> None:
    rng = np.random.default_rng(0)
    a = envs(saved_in)
    a.reset()
    actions = [rng.uniform(-1, 1, (a.num_envs, 2)).astype(np.float32) for _ in range(130)]
    for act in actions[:70]:
        a.step(act)
    state = a.get_state()
    assert state is not None and state["cattle_pos"].shape[0] == 5
    expected = [a.step(act) for act in actions[70:]]
    assert any(done.any() for _, _, done, _ in expected)  # episodes end and reset after the restore too
    b = envs(restored_in)
    b.seed(3)  # as SB3 seeds an env when it builds a model: the restore must not be undone by it
    b.set_state(state)
    for (obs, reward, done, info), act in zip(expected, actions[70:], strict=True):
        got = b.step(act)
        assert np.array_equal(got[0], obs) and np.array_equal(got[1], reward) and np.array_equal(got[2], done)
        assert [i.get("episode_end") for i in got[3]] == [i.get("episode_end") for i in info]
    assert np.array_equal(b.episodes_started, a.episodes_started)


def test_state_of_another_world_count_is_refused(envs) -> None:
    a = envs(1)
    a.reset()
    state = a.get_state()
    other = HerdingVecEnv(env_config(compose(CONFIG)), 4, seed=3, global_state_in_obs=True)
    try:
        with pytest.raises(ValueError, match="5 worlds: this environment has 4"):
            other.set_state(state)
    finally:
        other.close()


def test_nothing_to_capture_before_the_first_reset_and_pybullet_says_it_cannot() -> None:
    core = HerdingEnvCore(env_config(compose(CONFIG)), 2, seed=0)
    assert core.get_state() is None
    core.reset()
    assert set(core.get_state()) >= {"cattle_pos", "drones/pos", "action_buffer", "episodes_started"}
    bullet = HerdingEnvCore(env_config(compose([*CONFIG, "env.backend=pybullet"])), 1, seed=0)
    try:
        bullet.reset()
        with pytest.raises(StateNotRestorable, match="PybulletDrones drone backend cannot capture"):
            bullet.get_state()
    finally:
        bullet.close()


def test_a_pybullet_checkpoint_keeps_the_scenario_counters_and_restarts_the_episodes(tmp_path) -> None:
    """The bound of what a pybullet run cannot restore: the episodes in progress, at most one a world, are
    replaced by the next scenarios of the sequence; weights, streams and counters are restored as ever."""
    from herdctl.tracking import RunFolder
    from herdctl.tracking.checkpoint import read_arrays, read_state
    from herdctl.train.plan import plan_training
    from herdctl.train.trainer import Trainer

    args = [*CONFIG, "env.backend=pybullet", "algo.n_worlds=1", "algo.env_processes=1", "drones.max=4"]
    plan = plan_training(compose(args))
    run = RunFolder.create(tmp_path, "bullet", plan.config, seed=0)
    first = Trainer(plan, run)
    try:
        first.model._last_obs = first.vec.reset()
        for _ in range(3):
            first.vec.step(np.zeros((first.vec.num_envs, 2), dtype=np.float32))
        path = first.write("bullet.zip", first._capture())
        counters = first.herding.episodes_started
    finally:
        first.herding.close()
    state = read_state(path)
    assert state["episodes_in_progress"] is False and state["episodes_started"] == counters.tolist()
    assert not any(name.startswith("env/") for name in read_arrays(path))
    second = Trainer(plan, run, resume_from=path)
    try:
        assert second.model._last_obs is None  # learn() starts new episodes ...
        assert np.array_equal(second.herding.episodes_started, counters)  # ... the next ones of the sequence
    finally:
        second.herding.close()
