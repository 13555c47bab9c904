"""Return normalisation for PPO: rewards divided by a running std of the discounted return.

The arithmetic of SB3's ``VecNormalize(norm_obs=False, norm_reward=True)``: each slot's discounted return
``R <- gamma R + r`` updates a running mean and variance, the reward handed on is ``clip(r / sqrt(var +
1e-8), -10, 10)`` as float32, and ``R`` restarts at episode ends. Observations pass through untouched.
SB3's wrapper also deep-copies every observation batch and loops over all slots in Python each step to
normalise terminal observations; with herdctl's 1,536 slots that was a few per cent of a rollout.
"""

from __future__ import annotations

import numpy as np
from stable_baselines3.common.running_mean_std import RunningMeanStd
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper
from stable_baselines3.common.vec_env.base_vec_env import VecEnvStepReturn


class ReturnNormalizer(VecEnvWrapper):
    """Scale rewards by the running std of the discounted return (value normalisation for PPO).

    :param venv: the vectorised environment.
    :param gamma: discount of the return whose std scales the rewards.
    :param clip_reward: bound of the scaled reward.
    :param epsilon: added to the variance.

    :ivar ret_rms: the running mean and variance of the return (saved in checkpoints to resume).
    """

    def __init__(self, venv: VecEnv, gamma: float, clip_reward: float = 10.0, epsilon: float = 1e-8) -> None:
        super().__init__(venv)
        self.gamma = gamma
        self.clip_reward = clip_reward
        self.epsilon = epsilon
        self.ret_rms = RunningMeanStd(shape=())
        self.returns = np.zeros(self.num_envs)
        self.training = True

    def reset(self) -> np.ndarray:
        obs = self.venv.reset()
        self.returns = np.zeros(self.num_envs)
        return obs

    def step_wait(self) -> VecEnvStepReturn:
        obs, rewards, dones, infos = self.venv.step_wait()
        if self.training:
            self.returns = self.returns * self.gamma + rewards
            self.ret_rms.update(self.returns)
        scaled = np.clip(
            rewards / np.sqrt(self.ret_rms.var + self.epsilon), -self.clip_reward, self.clip_reward
        ).astype(np.float32)
        self.returns[dones] = 0
        return obs, scaled, dones, infos
