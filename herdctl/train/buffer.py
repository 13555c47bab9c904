"""A rollout buffer that leaves padded drone slots out of the PPO loss.

Worlds have fixed-size drone slots; an episode with fewer drones than slots pads the rest (zero observation,
its "active" flag 0). Those rows must not train the policy or the critic (FACTS section 5), nor count in the
advantage normalisation of a minibatch. The buffer reads each row's flag from the observation it stores and
serves minibatches drawn from active rows only, so a rollout with padded slots yields exactly the gradient of
the same rollout without them. GAE is per slot and cut at episode ends, so padded rows never leak into the
returns of active ones.
"""

from __future__ import annotations

from collections.abc import Generator
from typing import Any

import numpy as np
import torch as th
from stable_baselines3.common.buffers import RolloutBuffer
from stable_baselines3.common.type_aliases import RolloutBufferSamples


class MaskedRolloutBuffer(RolloutBuffer):
    """SB3 ``RolloutBuffer`` that yields samples of active slots only.

    Args:
        active_flag_index: index in the (flat) observation of the slot's active flag (1 active, 0 padded).
        *args, **kwargs: as for ``RolloutBuffer`` (``buffer_size``, spaces, ``n_envs``, ...).
    """

    active: np.ndarray

    def __init__(self, *args: Any, active_flag_index: int, **kwargs: Any) -> None:
        self.active_flag_index = active_flag_index
        super().__init__(*args, **kwargs)

    def reset(self) -> None:
        self.active = np.zeros((self.buffer_size, self.n_envs), dtype=bool)
        super().reset()

    def add(
        self,
        obs: np.ndarray,
        action: np.ndarray,
        reward: np.ndarray,
        episode_start: np.ndarray,
        value: th.Tensor,
        log_prob: th.Tensor,
    ) -> None:
        # SB3's add, less its intermediate copies (np.array(x), tensor.clone()): NumPy copies on assignment,
        # and the observations alone are 1,536 x 208 floats a step here.
        obs = np.asarray(obs)
        self.active[self.pos] = obs[:, self.active_flag_index] > 0.5
        self.observations[self.pos] = obs
        self.actions[self.pos] = np.asarray(action).reshape(self.n_envs, self.action_dim)
        self.rewards[self.pos] = reward
        self.episode_starts[self.pos] = episode_start
        self.values[self.pos] = value.detach().cpu().numpy().reshape(-1)
        self.log_probs[self.pos] = log_prob.detach().cpu().numpy().reshape(-1)
        self.pos += 1
        if self.pos == self.buffer_size:
            self.full = True

    @property
    def active_count(self) -> int:
        """Rows of the full buffer that belong to drones that flew."""
        return int(self.active.sum())

    def get(self, batch_size: int | None = None) -> Generator[RolloutBufferSamples, None, None]:
        assert self.full, "the rollout buffer is not full"
        if not self.generator_ready:
            # Once per rollout: the active rows, flattened as SB3 does, become tensors; a minibatch is then
            # one torch gather per field (SB3 gathers with NumPy and copies into new tensors each time,
            # about a seventh of an update here).
            active_rows = np.flatnonzero(self.swap_and_flatten(self.active))
            self._active = {}
            for name in ("observations", "actions", "values", "log_probs", "advantages", "returns"):
                flat = self.swap_and_flatten(self.__dict__[name])
                self.__dict__[name] = flat
                rows = flat[active_rows]
                self._active[name] = th.from_numpy(
                    rows.reshape(len(rows), -1) if name != "observations" else rows
                )
            self._active_count = len(active_rows)
            self.generator_ready = True
        # The global NumPy stream, as SB3's own buffer: PPO(seed=...) seeds it, so runs stay reproducible.
        order = th.from_numpy(np.random.permutation(self._active_count))  # noqa: NPY002
        if batch_size is None:
            batch_size = self._active_count
        for start in range(0, self._active_count, batch_size):
            yield self._samples(order[start : start + batch_size])

    def _samples(self, rows: th.Tensor) -> RolloutBufferSamples:
        """The minibatch of the active rows ``rows`` (indices into the active rows, in order)."""
        a = self._active
        return RolloutBufferSamples(
            a["observations"][rows],
            a["actions"][rows].float(),
            a["values"][rows].flatten(),
            a["log_probs"][rows].flatten(),
            a["advantages"][rows].flatten(),
            a["returns"][rows].flatten(),
        )
