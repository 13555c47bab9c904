"""The shared actor / centralised critic policy and the masked rollout buffer."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
import torch as th
from gymnasium import spaces
from stable_baselines3 import PPO
from stable_baselines3.common.buffers import RolloutBuffer
from stable_baselines3.common.logger import configure
from stable_baselines3.common.vec_env import VecEnv

from herdctl.train.buffer import MaskedRolloutBuffer
from herdctl.train.policy import SharedActorCentralCriticPolicy

pytestmark = pytest.mark.filterwarnings("ignore:You have specified a mini-batch size")

LOCAL, GLOBAL = 6, 5  # local observation (its last value is the active flag) and global state lengths
FLAG = LOCAL - 1
OBS_SPACE = spaces.Box(-10.0, 10.0, shape=(LOCAL + GLOBAL,), dtype=np.float32)
ACT_SPACE = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)


class SpacesOnly(VecEnv):
    """A VecEnv that only carries spaces: these tests fill the rollout buffer by hand."""

    def __init__(self, n_envs: int) -> None:
        super().__init__(n_envs, OBS_SPACE, ACT_SPACE)

    def get_attr(self, attr_name: str, indices: Any = None) -> list[Any]:
        return [None] * self.num_envs

    def _unused(self, *args: Any, **kwargs: Any) -> Any:
        raise AssertionError("not stepped in these tests")

    reset = step_async = step_wait = close = set_attr = env_method = env_is_wrapped = _unused  # type: ignore


def make_policy() -> SharedActorCentralCriticPolicy:
    th.manual_seed(0)
    return SharedActorCentralCriticPolicy(OBS_SPACE, ACT_SPACE, lambda _: 3e-4, actor_obs_dim=LOCAL)


def test_actor_ignores_the_global_state_and_the_critic_reads_it() -> None:
    policy = make_policy()
    obs = th.randn(32, LOCAL + GLOBAL)
    other = obs.clone()
    other[:, LOCAL:] = th.randn(32, GLOBAL) * 5
    with th.no_grad():
        mean_a = policy.get_distribution(obs).distribution.mean
        mean_b = policy.get_distribution(other).distribution.mean
        value_a, value_b = policy.predict_values(obs), policy.predict_values(other)
    th.testing.assert_close(mean_a, mean_b, rtol=0, atol=0)
    assert not th.allclose(value_a, value_b)
    # ... while the local slice does move the actor.
    moved = obs.clone()
    moved[:, :FLAG] += 1.0
    with th.no_grad():
        assert not th.allclose(policy.get_distribution(moved).distribution.mean, mean_a)


def make_ppo(n_envs: int, buffer_class: type[RolloutBuffer]) -> PPO:
    kwargs: dict[str, Any] = {"active_flag_index": FLAG} if buffer_class is MaskedRolloutBuffer else {}
    model = PPO(
        SharedActorCentralCriticPolicy,
        SpacesOnly(n_envs),
        n_steps=8,
        batch_size=24,  # one minibatch holding every active row (3 slots x 8 steps): order-free gradient
        n_epochs=1,
        seed=0,
        device="cpu",
        policy_kwargs={"actor_obs_dim": LOCAL, "net_arch": [16]},
        rollout_buffer_class=buffer_class,
        rollout_buffer_kwargs=kwargs,
    )
    model.set_logger(configure(folder=None, format_strings=[]))
    return model


def fill(model: PPO, data: dict[str, np.ndarray]) -> None:
    buf = model.rollout_buffer
    with th.no_grad():
        for t in range(buf.buffer_size):
            obs = th.as_tensor(data["obs"][t])
            _, values, log_probs = model.policy(obs)
            actions = th.as_tensor(data["actions"][t])
            _, log_probs, _ = model.policy.evaluate_actions(obs, actions)
            buf.add(
                data["obs"][t], data["actions"][t], data["rewards"][t], data["starts"][t], values, log_probs
            )
        last = model.policy.predict_values(th.as_tensor(data["last_obs"]))
    buf.compute_returns_and_advantage(last, np.zeros(buf.n_envs, dtype=bool))


def rollout(n_envs: int, padded: list[int], seed: int = 1) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(seed)
    obs = rng.normal(size=(8, n_envs, LOCAL + GLOBAL)).astype(np.float32)
    obs[:, :, FLAG] = 1.0
    obs[:, padded, :LOCAL] = 0.0  # padded slots: zero observation, flag 0
    last = rng.normal(size=(n_envs, LOCAL + GLOBAL)).astype(np.float32)
    return {
        "obs": obs,
        "actions": rng.uniform(-1, 1, size=(8, n_envs, 2)).astype(np.float32),
        "rewards": np.where(np.isin(np.arange(n_envs), padded), 0.0, rng.normal(size=(8, n_envs))).astype(
            np.float32
        ),
        "starts": np.zeros((8, n_envs), dtype=np.float32),
        "last_obs": last,
    }


def trained_parameters(n_envs: int, data: dict[str, np.ndarray], buffer_class: type[RolloutBuffer]) -> list:
    model = make_ppo(n_envs, buffer_class)
    fill(model, data)
    model.train()
    return [p.detach().clone() for p in model.policy.parameters()]


def test_padded_slots_do_not_change_the_update() -> None:
    padded_data = rollout(5, padded=[1, 4])
    active = [0, 2, 3]
    compact = {
        k: (v[:, active] if v.ndim == 3 or k in ("rewards", "starts") else v[active])
        for k, v in padded_data.items()
    }
    with_padding = trained_parameters(5, padded_data, MaskedRolloutBuffer)
    without = trained_parameters(3, compact, MaskedRolloutBuffer)
    for a, b in zip(with_padding, without, strict=True):
        th.testing.assert_close(a, b, rtol=1e-5, atol=1e-6)
    # Control: SB3's plain buffer trains on the padded rows too, and the update differs.
    plain = trained_parameters(5, padded_data, RolloutBuffer)
    assert any(not th.allclose(a, b, atol=1e-6) for a, b in zip(plain, without, strict=True))


def test_masked_buffer_counts_active_rows() -> None:
    model = make_ppo(5, MaskedRolloutBuffer)
    fill(model, rollout(5, padded=[1, 4]))
    assert model.rollout_buffer.active_count == 8 * 3
    rows = sum(len(s.observations) for s in model.rollout_buffer.get(7))
    assert rows == 24


@pytest.mark.parametrize("bad", [0, LOCAL + GLOBAL + 1])
def test_actor_slice_must_fit_the_observation(bad: int) -> None:
    with pytest.raises(ValueError, match="actor_obs_dim"):
        SharedActorCentralCriticPolicy(OBS_SPACE, ACT_SPACE, lambda _: 3e-4, actor_obs_dim=bad)
