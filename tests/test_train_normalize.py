"""The return normaliser against SB3's VecNormalize."""

from __future__ import annotations

import numpy as np
from gymnasium import spaces
from stable_baselines3.common.vec_env import VecEnv, VecNormalize

from herdctl.train.normalize import ReturnNormalizer


class _Scripted(VecEnv):
    """Four slots replaying a fixed reward and done sequence."""

    def __init__(self, rewards: np.ndarray, dones: np.ndarray) -> None:
        super().__init__(4, spaces.Box(-1, 1, (3,), np.float32), spaces.Box(-1, 1, (2,), np.float32))
        self.rewards, self.dones, self.t = rewards, dones, 0

    def reset(self):
        self.t = 0
        return np.zeros((4, 3), np.float32)

    def step_async(self, actions):
        pass

    def step_wait(self):
        t = self.t
        self.t += 1
        obs = np.full((4, 3), t, np.float32)
        return obs, self.rewards[t].copy(), self.dones[t].copy(), [{} for _ in range(4)]

    def close(self):
        pass

    def get_attr(self, name, indices=None):
        return [None] * 4

    def set_attr(self, name, value, indices=None):
        pass

    def env_method(self, name, *args, indices=None, **kwargs):
        return [None] * 4

    def env_is_wrapped(self, wrapper_class, indices=None):
        return [False] * 4


def test_return_normaliser_scales_rewards_exactly_as_vecnormalize():
    rng = np.random.default_rng(0)
    rewards = rng.normal(2.0, 3.0, (200, 4))
    dones = rng.random((200, 4)) < 0.05
    ours = ReturnNormalizer(_Scripted(rewards, dones), gamma=0.99)
    sb3 = VecNormalize(_Scripted(rewards, dones), norm_obs=False, norm_reward=True, gamma=0.99)
    ours.reset(), sb3.reset()
    for _ in range(200):
        ours.step_async(None), sb3.step_async(None)
        o1, r1, d1, _ = ours.step_wait()
        o2, r2, d2, _ = sb3.step_wait()
        np.testing.assert_array_equal(r1, r2)
        np.testing.assert_array_equal(o1, o2)
        assert r1.dtype == np.float32
    assert ours.ret_rms.var == sb3.ret_rms.var and ours.ret_rms.count == sb3.ret_rms.count
    assert np.abs(r1).max() > 0  # not all zero
