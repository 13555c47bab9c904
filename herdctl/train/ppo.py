"""SB3's PPO with a rollout loop fitted to herdctl's environment: it acts for flying drones only, and the
critic's forward pass runs while the environment's worker processes step.

SB3's ``collect_rollouts`` runs actor and critic together, then steps the environment, then, slot by slot in
Python, bootstraps the slots whose episode hit the time limit. Here, per step:

1. the actor samples actions for the slots that hold a flying drone (a padded slot's action and value are
   never used: the buffer trains on flying rows only and GAE is cut at episode ends, where a slot can
   change from padded to flying; levels with 4-12 drones in 12 slots pad a third of the slots);
2. ``step_async`` hands the actions to the environment, whose worker processes start stepping
   (:mod:`herdctl.env.shards`);
3. the critic values the same flying slots meanwhile;
4. ``step_wait`` steps this process's own worlds and collects the workers';
5. the time-limit bootstrap values every truncated flying slot in one batch.

Everything the buffer and the callbacks see is what SB3's loop gives them (``obs_tensor``, ``actions``,
``rewards``, ``dones``, ``infos`` in the callback's locals), so callbacks and checkpoints work unchanged and
checkpoints load with plain ``PPO.load``.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3 import PPO
from stable_baselines3.common.buffers import RolloutBuffer
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.vec_env import VecEnv


class HerdingPPO(PPO):
    """PPO over a :class:`herdctl.env.HerdingVecEnv` (possibly wrapped), every slot one drone.

    Attributes:
        active_flag_index: index of the slot observation's active flag (1 a flying drone, 0 padded).
        rollout_threads: torch threads while collecting rollouts (None: those set for the updates).
    """

    active_flag_index: int = -1
    rollout_threads: int | None = None

    def _update_info_buffer(self, infos: list[dict[str, Any]], dones: np.ndarray | None = None) -> None:
        # herdctl's environment reports episodes through the curriculum callback; SB3 would scan every slot's
        # info dict every step for a Monitor's ``episode`` entry that never comes.
        return

    def collect_rollouts(
        self, env: VecEnv, callback: BaseCallback, rollout_buffer: RolloutBuffer, n_rollout_steps: int
    ) -> bool:
        """Fill ``rollout_buffer`` with ``n_rollout_steps`` steps of every slot (SB3's contract)."""
        assert self._last_obs is not None, "no previous observation"
        assert not self.use_sde, "herdctl's rollout loop samples plain Gaussian actions"
        assert isinstance(self.action_space, spaces.Box)
        threads = th.get_num_threads()
        if self.rollout_threads is not None and self.rollout_threads != threads:
            th.set_num_threads(self.rollout_threads)
        try:
            return self._collect(env, callback, rollout_buffer, n_rollout_steps)
        finally:
            th.set_num_threads(threads)

    def _collect(
        self, env: VecEnv, callback: BaseCallback, rollout_buffer: RolloutBuffer, n_rollout_steps: int
    ) -> bool:
        policy = self.policy
        policy.set_training_mode(False)
        rollout_buffer.reset()
        callback.on_rollout_start()
        low, high = self.action_space.low, self.action_space.high
        actions = np.zeros((env.num_envs, *self.action_space.shape), dtype=np.float32)
        log_probs = th.zeros(env.num_envs)
        values = th.zeros(env.num_envs, 1)
        new_obs, dones = self._last_obs, self._last_episode_starts
        for _ in range(n_rollout_steps):
            obs = self._last_obs
            assert isinstance(obs, np.ndarray)
            obs_tensor = th.as_tensor(obs)
            flying = np.flatnonzero(obs[:, self.active_flag_index] > 0.5)
            rows = th.as_tensor(flying)
            flying_obs = obs_tensor[rows]
            actions[:] = 0.0
            log_probs.zero_()
            values.zero_()
            with th.no_grad():
                if flying.size:
                    acted, log_prob = policy.act(flying_obs)
                    actions[flying] = acted.numpy()
                    log_probs[rows] = log_prob
                env.step_async(np.clip(actions, low, high))
                if flying.size:
                    values[rows] = policy.predict_values(flying_obs)
            new_obs, rewards, dones, infos = env.step_wait()
            self.num_timesteps += env.num_envs
            callback.update_locals(locals())
            if not callback.on_step():
                return False
            self._bootstrap_time_limits(rewards, dones, infos)
            rollout_buffer.add(obs, actions, rewards, self._last_episode_starts, values, log_probs)
            self._last_obs = new_obs
            self._last_episode_starts = dones
        with th.no_grad():
            values = policy.predict_values(th.as_tensor(new_obs))  # padded rows too: once a rollout, cheap
        rollout_buffer.compute_returns_and_advantage(last_values=values, dones=dones)
        callback.update_locals(locals())
        callback.on_rollout_end()
        return True

    def _bootstrap_time_limits(
        self, rewards: np.ndarray, dones: np.ndarray, infos: list[dict[str, Any]]
    ) -> None:
        """Add ``gamma * V(terminal observation)`` to the reward of every flying slot whose episode hit the
        time limit (SB3 issue #633), all in one forward pass."""
        slots = [
            i
            for i in np.flatnonzero(dones)
            if infos[i].get("TimeLimit.truncated", False) and infos[i].get("terminal_observation") is not None
        ]
        if not slots:
            return
        terminal = np.stack([infos[i]["terminal_observation"] for i in slots])
        keep = terminal[:, self.active_flag_index] > 0.5
        if not keep.any():
            return
        idx = np.asarray(slots)[keep]
        with th.no_grad():
            values = self.policy.predict_values(th.as_tensor(terminal[keep])).numpy().reshape(-1)
        rewards[idx] += self.gamma * values
