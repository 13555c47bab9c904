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
        self.active[self.pos] = np.asarray(obs)[:, self.active_flag_index] > 0.5
        super().add(obs, action, reward, episode_start, value, log_prob)

    @property
    def active_count(self) -> int:
        """Rows of the full buffer that belong to drones that flew."""
        return int(self.active.sum())

    def get(self, batch_size: int | None = None) -> Generator[RolloutBufferSamples, None, None]:
        assert self.full, "the rollout buffer is not full"
        if not self.generator_ready:
            for name in ("observations", "actions", "values", "log_probs", "advantages", "returns"):
                self.__dict__[name] = self.swap_and_flatten(self.__dict__[name])
            self._active_rows = np.flatnonzero(self.swap_and_flatten(self.active))
            self.generator_ready = True
        # The global NumPy stream, as SB3's own buffer: PPO(seed=...) seeds it, so runs stay reproducible.
        rows = self._active_rows[np.random.permutation(len(self._active_rows))]  # noqa: NPY002
        if batch_size is None:
            batch_size = len(rows)
        for start in range(0, len(rows), batch_size):
            yield self._get_samples(rows[start : start + batch_size])
