"""The PettingZoo and SB3 adaptors: API checkers, the VecEnv contract, padding, determinism."""

from __future__ import annotations

import dataclasses
import warnings

import numpy as np
import pytest

from herdctl.config.schema import DronesConfig, WorldConfig
from herdctl.env import HerdingEnvConfig, HerdingParallelEnv, HerdingVecEnv, TaskConfig, TerminationConfig


def _config(slots: int = 6, episode_seconds: float = 1.0, min_drones: int = 3) -> HerdingEnvConfig:
    drones = DronesConfig(min=min_drones, max=slots)
    task = TaskConfig(drones=drones, termination=TerminationConfig(episode_seconds=episode_seconds))
    return HerdingEnvConfig(world=WorldConfig(drones=drones), task=task)


# -- PettingZoo ----------------------------------------------------------------------------------------------
def test_pettingzoo_parallel_api_test():
    from pettingzoo.test import parallel_api_test

    env = HerdingParallelEnv(_config(episode_seconds=0.5), seed=0)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        parallel_api_test(env, num_cycles=100)
    # The only warning allowed: fewer drones fly than there are slots (padding), by design.
    unexpected = [str(w.message) for w in caught if "not all possible_agents" not in str(w.message)]
    assert unexpected == []


def test_pettingzoo_seed_and_state_tests():
    from pettingzoo.test import parallel_seed_test
    from pettingzoo.test.state_test import test_parallel_env as parallel_state_test

    parallel_seed_test(lambda: HerdingParallelEnv(_config(episode_seconds=0.5)), num_cycles=50)
    parallel_state_test(HerdingParallelEnv(_config()))


def test_pettingzoo_agents_are_the_flying_drones():
    env = HerdingParallelEnv(_config(slots=12, min_drones=4), seed=1)
    counts = set()
    for scenario in range(12):
        obs, infos = env.reset(options={"scenario_id": scenario})
        assert env.agents == [f"drone_{i}" for i in range(len(env.agents))]
        assert set(obs) == set(env.agents) == set(infos)
        counts.add(len(env.agents))
    assert counts <= set(range(4, 13)) and len(counts) > 1
    env.reset(options={"drone_count": 7})
    assert len(env.agents) == 7
    obs, rewards, terms, truncs, infos = env.step({a: env.action_space(a).sample() for a in env.agents})
    assert set(infos["drone_0"]["reward_terms"]) >= {"centroid", "drone_drone", "drone_cattle"}
    assert env.state().shape == env.state_space.shape
    with pytest.raises(KeyError, match="drone_9"):
        env.step({"drone_9": np.zeros(2)})


def test_pettingzoo_episode_end_empties_the_agents():
    env = HerdingParallelEnv(_config(episode_seconds=3 / 60), seed=0)
    env.reset(seed=0)
    for _ in range(3):
        _, _, terms, truncs, infos = env.step({a: np.zeros(2) for a in env.agents})
    assert all(truncs.values()) and not any(terms.values())
    assert {i["episode_end"] for i in infos.values()} == {"time_limit"}
    assert env.agents == []


# -- SB3 VecEnv ----------------------------------------------------------------------------------------------
def test_vecenv_contract_and_auto_reset():
    env = HerdingVecEnv(_config(slots=6, episode_seconds=4 / 60), n_worlds=3, seed=0)
    assert env.num_envs == 18
    obs = env.reset()
    assert obs.shape == (18, env.observation_space.shape[0]) and obs.dtype == np.float32
    assert env.observation_space.contains(obs[0]) and env.action_space.shape == (2,)
    mask = env.active_mask
    assert mask.shape == (18,) and mask.dtype == bool
    rng = np.random.default_rng(0)
    for _ in range(4):
        before = env.core.action_buffer.copy()
        actions = rng.uniform(-1, 1, (18, 2)).astype(np.float32)
        obs, rewards, dones, infos = env.step(actions)
        assert obs.shape == (18, env.observation_space.shape[0]) and obs.dtype == np.float32
        assert rewards.shape == (18,) and rewards.dtype == np.float32 and dones.dtype == bool
        assert len(infos) == 18
        # Padded slots: zero observation, zero reward, every step.
        assert not obs[~env.active_mask].any() and not rewards[~mask].any()
        assert obs[env.active_mask].any(axis=1).all()
        assert set(env.reward_terms) >= {"centroid", "drone_drone", "drone_cattle", "failure"}
        assert all(t.shape == (18,) for t in env.reward_terms.values())
    # The fourth step hit the 4-step time limit everywhere: done, truncated, terminal obs kept, reset.
    assert dones.all()
    for i, info in enumerate(infos):
        assert info["TimeLimit.truncated"] is True and info["episode_end"] == "time_limit"
        assert info["terminal_observation"].shape == obs[i].shape
        assert info["terminal_global_state"].shape == env.state_space.shape
    buf = env.layout["action_buffer"]
    active = np.flatnonzero(mask)
    last_action = np.clip(actions[active], -1, 1)
    last_action /= np.maximum(np.hypot(*last_action.T), 1.0)[:, None]
    terminal_buffers = np.stack([infos[i]["terminal_observation"] for i in active])[:, buf.index]
    np.testing.assert_allclose(terminal_buffers[:, :2], last_action, atol=1e-6)
    assert not obs[:, buf.index].any()  # the new episodes start with an empty buffer
    assert (env.core.world.steps == 0).all()
    assert before.any()


def test_vecenv_termination_is_not_truncation():
    config = _config(slots=4, episode_seconds=10.0)
    env = HerdingVecEnv(config, n_worlds=2, seed=0)
    env.reset()
    xy = np.array(
        [[(0.0, 0.0), (0.1, 0.0), (0.0, 1.0), (1.0, 1.0)], [(0.0, 0.0), (1.0, 0.0), (0.0, 1.0), (1, 1)]]
    )
    cows = np.stack(np.meshgrid(np.arange(4.0), np.arange(4.0)), -1).reshape(1, 16, 2).repeat(2, 0) + 4.0
    env.core.reset_scene(xy, np.ones((2, 4), bool), cows)
    _, rewards, dones, infos = env.step(np.zeros((8, 2), np.float32))
    assert dones.tolist() == [True] * 4 + [False] * 4
    assert infos[0]["TimeLimit.truncated"] is False and infos[0]["episode_end"] == "collision"
    assert "terminal_observation" not in infos[4]
    assert env.last_endings["collision"].tolist() == [True, False]


def test_vecenv_global_state_and_wrapper_forwarding():
    from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

    env = HerdingVecEnv(_config(slots=4), n_worlds=2, seed=0)
    wrapped = VecNormalize(VecMonitor(env), norm_reward=False)
    wrapped.reset()
    state = wrapped.global_state()
    assert state.shape == (8, env.state_space.shape[0])
    np.testing.assert_array_equal(state[0], state[3])  # one world, four slots
    assert wrapped.active_mask.shape == (8,)
    assert wrapped.env_method("set_task", env.task) == [None] * 8


def _rollout(seed: int, steps: int = 90):
    env = HerdingVecEnv(_config(slots=5, episode_seconds=0.5), n_worlds=2, seed=0)
    env.seed(seed)
    obs = [env.reset()]
    rng = np.random.default_rng(123)
    rewards = []
    for _ in range(steps):
        o, r, _, _ = env.step(rng.uniform(-1, 1, (env.num_envs, 2)))
        obs.append(o)
        rewards.append(r)
    return np.stack(obs), np.stack(rewards), env.core.world.scenario_id.copy()


def test_same_seed_same_episode():
    obs_a, rew_a, ids_a = _rollout(7)
    obs_b, rew_b, ids_b = _rollout(7)
    np.testing.assert_array_equal(obs_a, obs_b)
    np.testing.assert_array_equal(rew_a, rew_b)
    assert (ids_a > 1).all()  # the 90 steps spanned several 30-step episodes, resets included
    obs_c, _, _ = _rollout(8)
    assert not np.array_equal(obs_a, obs_c)


def test_sb3_ppo_trains_on_the_vecenv():
    from stable_baselines3 import PPO

    env = HerdingVecEnv(_config(slots=4, episode_seconds=0.25), n_worlds=2, seed=0)
    model = PPO("MlpPolicy", env, n_steps=16, batch_size=64, n_epochs=1, seed=0, device="cpu")
    model.learn(total_timesteps=256)
    assert model.num_timesteps >= 256


def test_vecenv_global_state_in_obs():
    plain = HerdingVecEnv(_config(slots=4, episode_seconds=3 / 60), n_worlds=2, seed=0)
    joined = HerdingVecEnv(
        _config(slots=4, episode_seconds=3 / 60), n_worlds=2, seed=0, global_state_in_obs=True
    )
    o = joined.actor_obs_dim
    assert o == plain.observation_space.shape[0]
    assert joined.observation_space.shape[0] == o + joined.state_space.shape[0] == joined.slot_layout.size
    assert joined.slot_layout["state/time_left"].stop == joined.slot_layout.size
    assert joined.active_flag_index == plain.layout["active"].offset == o - 1
    rng = np.random.default_rng(0)
    obs_p, obs_j = plain.reset(), joined.reset()
    for _ in range(3):
        np.testing.assert_array_equal(obs_j[:, :o], obs_p)
        state = joined.global_state()
        active = joined.active_mask
        np.testing.assert_array_equal(obs_j[active, o:], state[active])
        assert not obs_j[~active].any()
        actions = rng.uniform(-1, 1, (8, 2))
        obs_p, _, _, infos_p = plain.step(actions)
        terminal_state = joined.world_global_state()
        obs_j, _, dones, infos_j = joined.step(actions)
    assert dones.all()  # the third step is the time limit
    first = int(np.flatnonzero(active)[0])
    terminal = infos_j[first]["terminal_observation"]
    np.testing.assert_array_equal(terminal[:o], infos_p[first]["terminal_observation"])
    np.testing.assert_array_equal(terminal[o:], infos_j[first]["terminal_global_state"])
    assert not np.array_equal(terminal[o:], terminal_state[0])  # the state after the last step, not before


def test_herdctl_policy_and_masked_buffer_train_on_the_vecenv():
    from stable_baselines3 import PPO

    from herdctl.train.buffer import MaskedRolloutBuffer
    from herdctl.train.policy import SharedActorCentralCriticPolicy

    env = HerdingVecEnv(_config(slots=4, episode_seconds=0.25), n_worlds=2, seed=0, global_state_in_obs=True)
    model = PPO(
        SharedActorCentralCriticPolicy,
        env,
        n_steps=16,
        batch_size=64,
        n_epochs=1,
        seed=0,
        device="cpu",
        policy_kwargs={"actor_obs_dim": env.actor_obs_dim, "net_arch": [16]},
        rollout_buffer_class=MaskedRolloutBuffer,
        rollout_buffer_kwargs={"active_flag_index": env.active_flag_index},
    )
    model.learn(total_timesteps=128)
    buffer = model.rollout_buffer
    assert 0 < buffer.active_count < buffer.buffer_size * env.num_envs  # padded slots were left out


def test_task_config_of_a_curriculum_level():
    from herdctl.config.hydra import compose
    from herdctl.env import env_config, task_config

    env = HerdingVecEnv(env_config(compose([])), n_worlds=2, seed=0)
    level = ["drones.min=4", "drones.max=4", "termination.episode_seconds=40", "reward.weights.centroid=0.0"]
    task = task_config(compose(level))
    env.set_task(task)
    assert env.core.max_steps == 40 * 60 and env.task.reward.weights.centroid == 0.0
    env.reset()
    assert env.num_envs == 24 and (env.core.active_mask.sum(1) == 4).all()  # slots stay 12


def test_set_task_reaches_the_core():
    env = HerdingVecEnv(_config(slots=6, min_drones=3), n_worlds=4, seed=0)
    task = env.task
    env.set_task(dataclasses.replace(task, drones=DronesConfig(min=5, max=5)))
    env.reset()
    assert (env.core.active_mask.sum(1) == 5).all()
