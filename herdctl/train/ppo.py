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

Each slot's observation is ``[local observation | its world's global state]``, and the global state is the
same for every drone of a world-step. With a :class:`herdctl.train.buffer.WorldStepRolloutBuffer` the loop
hands the policy each flying drone's local part, each world's state once and the drone's world, so the
critic's first layer on the global state runs once per world-step instead of once per drone (in the rollout
and in the update, :meth:`HerdingPPO.train`); the actor gets the local part alone, a smaller copy.

:meth:`HerdingPPO.train` is SB3's ``PPO.train`` (the same losses, clipping, logging and early stop, line
for line) over that buffer's minibatches, drawn by ``minibatch``: ``"rows"`` as SB3 draws them, or
``"world_steps"``, every world-step's drones in one minibatch (see
:meth:`~herdctl.train.buffer.WorldStepRolloutBuffer.world_step_batches`).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch as th
import torch.nn.functional as F
from gymnasium import spaces
from stable_baselines3 import PPO
from stable_baselines3.common.buffers import RolloutBuffer
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.utils import explained_variance
from stable_baselines3.common.vec_env import VecEnv

from herdctl.train.buffer import WorldStepRolloutBuffer


class HerdingPPO(PPO):
    """PPO over a :class:`herdctl.env.HerdingVecEnv` (possibly wrapped), every slot one drone.

    :ivar active_flag_index: index of the slot observation's active flag (1 a flying drone, 0 padded).
    :ivar rollout_threads: torch threads while collecting rollouts (None: those set for the updates).
    :ivar minibatch: how :meth:`train` draws minibatches from a ``WorldStepRolloutBuffer``: ``"world_steps"``
        or ``"rows"`` (SB3's draw).
    """

    active_flag_index: int = -1
    rollout_threads: int | None = None
    minibatch: str = "world_steps"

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
        split = isinstance(rollout_buffer, WorldStepRolloutBuffer)
        for _ in range(n_rollout_steps):
            obs = self._last_obs
            assert isinstance(obs, np.ndarray)
            obs_tensor = th.as_tensor(obs)
            flying = np.flatnonzero(obs[:, self.active_flag_index] > 0.5)
            rows = th.as_tensor(flying)
            actions[:] = 0.0
            log_probs.zero_()
            values.zero_()
            with th.no_grad():
                if split:  # each flying drone's local part, each world's global state once
                    assert isinstance(rollout_buffer, WorldStepRolloutBuffer)
                    local, state, index = self._split(obs_tensor, rows, rollout_buffer)
                    actor_input = local
                else:
                    actor_input = obs_tensor[rows]
                if flying.size:
                    acted, log_prob = policy.act(actor_input)
                    actions[flying] = acted.numpy()
                    log_probs[rows] = log_prob
                env.step_async(np.clip(actions, low, high))
                if flying.size:  # while the workers step
                    values[rows] = (
                        policy.predict_values_shared(local, state, index)
                        if split
                        else policy.predict_values(actor_input)
                    )
            new_obs, rewards, dones, infos = env.step_wait()
            self.num_timesteps += env.num_envs
            callback.update_locals(locals())
            if not callback.on_step():
                return False
            self._bootstrap_time_limits(rewards, dones, infos)
            rollout_buffer.add(obs, actions, rewards, self._last_episode_starts, values, log_probs)
            self._last_obs = new_obs
            self._last_episode_starts = dones
        with th.no_grad():  # padded rows too: once a rollout, cheap
            if split:
                assert isinstance(rollout_buffer, WorldStepRolloutBuffer)
                every = th.arange(env.num_envs)
                values = policy.predict_values_shared(
                    *self._split(th.as_tensor(new_obs), every, rollout_buffer)
                )
            else:
                values = policy.predict_values(th.as_tensor(new_obs))
        rollout_buffer.compute_returns_and_advantage(last_values=values, dones=dones)
        callback.update_locals(locals())
        callback.on_rollout_end()
        return True

    @staticmethod
    def _split(
        obs: th.Tensor, rows: th.Tensor, buffer: WorldStepRolloutBuffer
    ) -> tuple[th.Tensor, th.Tensor, th.Tensor]:
        """``(local part of the slots rows, every world's global state (from its slot 0, which always
        flies), each row's world)`` of the slot observations ``obs`` ``(W * D, obs_dim)``."""
        d, n = buffer.slots_per_world, buffer.local_dim
        local = obs[:, :n].index_select(0, rows)
        state = obs.view(-1, d, obs.shape[-1])[:, 0, n:]
        return local, state, th.div(rows, d, rounding_mode="floor")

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

    def train(self) -> None:
        """One PPO update on the rollout buffer: SB3's ``PPO.train``, line for line, but over a
        ``WorldStepRolloutBuffer``'s minibatches (the critic's global-state layer once per world-step of a
        minibatch); any other buffer goes to SB3's own."""
        buffer = self.rollout_buffer
        if not isinstance(buffer, WorldStepRolloutBuffer):
            return super().train()
        policy = self.policy
        policy.set_training_mode(True)
        self._update_learning_rate(policy.optimizer)
        clip_range = self.clip_range(self._current_progress_remaining)  # type: ignore[operator]
        clip_range_vf = None
        if self.clip_range_vf is not None:
            clip_range_vf = self.clip_range_vf(self._current_progress_remaining)  # type: ignore[operator]
        entropy_losses, pg_losses, value_losses, clip_fractions = [], [], [], []
        approx_kl_divs: list[np.ndarray] = []
        continue_training = True
        for epoch in range(self.n_epochs):
            approx_kl_divs = []
            for batch in buffer.world_step_batches(self.batch_size, self.minibatch):
                values, log_prob, entropy = policy.evaluate_actions_shared(
                    batch.local, batch.state, batch.index, batch.actions
                )
                values = values.flatten()
                advantages = batch.advantages
                if self.normalize_advantage and len(advantages) > 1:
                    advantages = (advantages - advantages.mean()) / (advantages.std() + 1e-8)
                ratio = th.exp(log_prob - batch.old_log_prob)
                policy_loss_1 = advantages * ratio
                policy_loss_2 = advantages * th.clamp(ratio, 1 - clip_range, 1 + clip_range)
                policy_loss = -th.min(policy_loss_1, policy_loss_2).mean()
                pg_losses.append(policy_loss.item())
                clip_fractions.append(th.mean((th.abs(ratio - 1) > clip_range).float()).item())
                if clip_range_vf is None:
                    values_pred = values
                else:
                    values_pred = batch.old_values + th.clamp(
                        values - batch.old_values, -clip_range_vf, clip_range_vf
                    )
                value_loss = F.mse_loss(batch.returns, values_pred)
                value_losses.append(value_loss.item())
                entropy_loss = -th.mean(-log_prob) if entropy is None else -th.mean(entropy)
                entropy_losses.append(entropy_loss.item())
                loss = policy_loss + self.ent_coef * entropy_loss + self.vf_coef * value_loss
                with th.no_grad():
                    log_ratio = log_prob - batch.old_log_prob
                    approx_kl_div = th.mean((th.exp(log_ratio) - 1) - log_ratio).cpu().numpy()
                    approx_kl_divs.append(approx_kl_div)
                if self.target_kl is not None and approx_kl_div > 1.5 * self.target_kl:
                    continue_training = False
                    if self.verbose >= 1:
                        print(f"Early stopping at step {epoch} due to reaching max kl: {approx_kl_div:.2f}")
                    break
                policy.optimizer.zero_grad()
                loss.backward()
                th.nn.utils.clip_grad_norm_(policy.parameters(), self.max_grad_norm)
                policy.optimizer.step()
            self._n_updates += 1
            if not continue_training:
                break
        explained_var = explained_variance(buffer.values.flatten(), buffer.returns.flatten())
        self.logger.record("train/entropy_loss", np.mean(entropy_losses))
        self.logger.record("train/policy_gradient_loss", np.mean(pg_losses))
        self.logger.record("train/value_loss", np.mean(value_losses))
        self.logger.record("train/approx_kl", np.mean(approx_kl_divs))
        self.logger.record("train/clip_fraction", np.mean(clip_fractions))
        self.logger.record("train/loss", loss.item())
        self.logger.record("train/explained_variance", explained_var)
        if hasattr(policy, "log_std"):
            self.logger.record("train/std", th.exp(policy.log_std).mean().item())
        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")
        self.logger.record("train/clip_range", clip_range)
        if clip_range_vf is not None:
            self.logger.record("train/clip_range_vf", clip_range_vf)
