"""A rollout buffer that leaves padded drone slots out of the PPO loss.

Worlds have fixed-size drone slots; an episode with fewer drones than slots pads the rest (zero observation,
its "active" flag 0). Those rows must not train the policy or the critic (docs/facts.md section 5), nor count
in the advantage normalisation of a minibatch. The buffer reads each row's flag from the observation it stores
and serves minibatches drawn from active rows only, so a rollout with padded slots yields exactly the gradient
of the same rollout without them. GAE is per slot and cut at episode ends, so padded rows never leak into the
returns of active ones."""

from __future__ import annotations

from collections.abc import Generator
from typing import Any, NamedTuple

import numpy as np
import torch as th
from stable_baselines3.common.buffers import RolloutBuffer
from stable_baselines3.common.type_aliases import RolloutBufferSamples


class MaskedRolloutBuffer(RolloutBuffer):
    """SB3 ``RolloutBuffer`` that yields samples of active slots only.

    :param active_flag_index: index in the (flat) observation of the slot's active flag (1 active, 0 padded).
    :param *args, **kwargs: as for ``RolloutBuffer`` (``buffer_size``, spaces, ``n_envs``, ...).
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
            a["observations"].index_select(0, rows),  # the same rows as a[...][rows], gathered faster
            a["actions"].index_select(0, rows).float(),
            a["values"].index_select(0, rows).flatten(),
            a["log_probs"].index_select(0, rows).flatten(),
            a["advantages"].index_select(0, rows).flatten(),
            a["returns"].index_select(0, rows).flatten(),
        )


class WorldStepSamples(NamedTuple):
    """A minibatch of drone-steps with each world-step's global state once.

    :param local: ``(B, local_dim)`` each drone's local observation (the actor's input).
    :param state: ``(M, state_dim)`` the global state of each world-step in the minibatch, once.
    :param index: ``(B,)`` int64, the row of ``state`` of each drone-step.
    :param actions: ``(B, action_dim)``.
    :param old_values, old_log_prob, advantages, returns: ``(B,)``.
    """

    local: th.Tensor
    state: th.Tensor
    index: th.Tensor
    actions: th.Tensor
    old_values: th.Tensor
    old_log_prob: th.Tensor
    advantages: th.Tensor
    returns: th.Tensor

    @property
    def observations(self) -> th.Tensor:
        """``(B, local_dim + state_dim)`` the slot observations ``[local | global state]`` themselves."""
        return th.cat([self.local, self.state.index_select(0, self.index)], dim=1)


MINIBATCHES = ("world_steps", "rows")


class WorldStepRolloutBuffer(MaskedRolloutBuffer):
    """A masked rollout buffer that keeps each world-step's global state once, not once per drone slot.

    Each slot's observation is ``[local observation | its world's global state]`` (``HerdingVecEnv`` with
    ``global_state_in_obs``), slots ``w * D .. w * D + D - 1`` the drones of world ``w``. The buffer stores
    each slot's local part ``(n_steps, n_envs, local_dim)`` and each world-step's state
    ``(n_steps, n_envs / D, state_dim)``, taken from the world's slot 0 (drones fill slots ``0 .. count - 1``
    and every world has one, so slot 0 always flies and carries the state; padded slots carry zeros). That is
    0.44 of the plain buffer's observation floats at 81 + 127 values and 12 slots.

    :meth:`get` keeps SB3's contract (``RolloutBufferSamples`` of whole observations, active rows only),
    so SB3's own ``PPO.train`` runs on it; :meth:`world_step_batches` serves :class:`WorldStepSamples` for
    a critic that computes its global-state layer once per world-step (``HerdingPPO.train``).

    :param active_flag_index: index in the slot observation of the active flag (1 flies, 0 padded).
    :param local_dim: length of the local part at the front of each slot observation.
    :param slots_per_world: drone slots per world, ``D``.
    :param *args, **kwargs: as for ``RolloutBuffer`` (``buffer_size``, spaces, ``n_envs``, ...).
    """

    local_obs: np.ndarray
    world_state: np.ndarray

    def __init__(
        self, *args: Any, active_flag_index: int, local_dim: int, slots_per_world: int, **kwargs: Any
    ):
        self.local_dim = local_dim
        self.slots_per_world = slots_per_world
        super().__init__(*args, active_flag_index=active_flag_index, **kwargs)
        obs_dim = int(np.prod(self.obs_shape))
        if not 0 < local_dim < obs_dim or not 0 <= active_flag_index < local_dim:
            raise ValueError(
                f"local_dim={local_dim}, active_flag_index={active_flag_index}: allowed "
                f"0 <= active_flag_index < local_dim < {obs_dim} (the slot observation's length)"
            )
        if slots_per_world < 1 or self.n_envs % slots_per_world:
            raise ValueError(
                f"slots_per_world={slots_per_world} must divide n_envs={self.n_envs} (worlds x drone slots)"
            )
        self.n_worlds = self.n_envs // slots_per_world

    def reset(self) -> None:
        # SB3's fields but the whole observations (n_steps x n_envs x obs_dim, 82 MB a rollout here).
        size, n = self.buffer_size, self.n_envs
        state_dim = int(np.prod(self.obs_shape)) - self.local_dim
        self.local_obs = np.zeros((size, n, self.local_dim), dtype=np.float32)
        self.world_state = np.zeros((size, n // self.slots_per_world, state_dim), dtype=np.float32)
        self.active = np.zeros((size, n), dtype=bool)
        self.actions = np.zeros((size, n, self.action_dim), dtype=np.float32)
        for name in ("rewards", "returns", "episode_starts", "values", "log_probs", "advantages"):
            setattr(self, name, np.zeros((size, n), dtype=np.float32))
        self.generator_ready = False
        self._prepared: dict[str, th.Tensor] | None = None
        self.pos, self.full = 0, False

    @property
    def observations(self) -> np.ndarray:  # type: ignore[override]
        """``(n_steps, n_envs, obs_dim)`` the slot observations as stored (rebuilt: for inspection)."""
        size, n, d = self.buffer_size, self.n_envs, self.slots_per_world
        state = np.repeat(self.world_state, d, axis=1).reshape(size, n, -1)
        out = np.concatenate([self.local_obs, state], axis=2)
        out[~self.active, self.local_dim :] = 0.0  # a padded slot's observation is all zeros
        return out

    def add(
        self,
        obs: np.ndarray,
        action: np.ndarray,
        reward: np.ndarray,
        episode_start: np.ndarray,
        value: th.Tensor,
        log_prob: th.Tensor,
    ) -> None:
        obs = np.asarray(obs)
        slots = obs.reshape(self.n_worlds, self.slots_per_world, -1)
        active = obs[:, self.active_flag_index] > 0.5
        if not active[:: self.slots_per_world].all():
            raise ValueError("a world's slot 0 is padded: its global state cannot be read from it")
        self.active[self.pos] = active
        self.local_obs[self.pos] = obs[:, : self.local_dim]
        self.world_state[self.pos] = slots[:, 0, self.local_dim :]
        self.actions[self.pos] = np.asarray(action).reshape(self.n_envs, self.action_dim)
        self.rewards[self.pos] = reward
        self.episode_starts[self.pos] = episode_start
        self.values[self.pos] = value.detach().cpu().numpy().reshape(-1)
        self.log_probs[self.pos] = log_prob.detach().cpu().numpy().reshape(-1)
        self.pos += 1
        if self.pos == self.buffer_size:
            self.full = True

    def _prepare(self) -> dict[str, th.Tensor]:
        """Once a rollout: the active rows' fields as tensors, in SB3's flattened order (slot-major: row
        ``slot * n_steps + step``), and each row's world-step ``step * n_worlds + world``."""
        if self._prepared is None:
            assert self.full, "the rollout buffer is not full"
            slot, step = np.nonzero(self.active.T)  # slot-major, as SB3's swap_and_flatten
            world_step = step * self.n_worlds + slot // self.slots_per_world
            p = {"local": th.from_numpy(self.local_obs[step, slot])}
            for name in ("actions", "values", "log_probs", "advantages", "returns"):
                field = self.__dict__[name][step, slot]
                p[name] = th.from_numpy(field.reshape(len(field), -1) if name == "actions" else field)
            p["state"] = th.from_numpy(self.world_state.reshape(-1, self.world_state.shape[-1]))
            p["world_step"] = th.from_numpy(world_step)
            # The rows of each world-step together, world-steps in order: for whole-world-step minibatches.
            by_world_step = np.argsort(world_step, kind="stable")
            counts = np.bincount(world_step, minlength=len(p["state"]))
            p["by_world_step"] = th.from_numpy(by_world_step)
            p["counts"] = th.from_numpy(counts)
            self._prepared = p
            self._active_count = len(step)
        return self._prepared

    def get(self, batch_size: int | None = None) -> Generator[RolloutBufferSamples, None, None]:
        """SB3's contract: minibatches of active rows, whole observations, drawn as SB3 draws them."""
        for s in self.world_step_batches(batch_size, "rows"):
            yield RolloutBufferSamples(
                s.observations, s.actions, s.old_values, s.old_log_prob, s.advantages, s.returns
            )

    def world_step_batches(
        self, batch_size: int | None = None, minibatch: str = "world_steps"
    ) -> Generator[WorldStepSamples, None, None]:
        """One epoch of minibatches of the active rows, every row once.

        :param batch_size: rows per minibatch (None: one minibatch of every row).
        :param minibatch: ``"rows"``, SB3's draw: a random permutation of the rows, cut every ``batch_size``
            rows (a minibatch holds about 0.66 of its rows' world-steps at 8 of 12 slots flying, so the
            global-state layer is computed for that many); ``"world_steps"``: a random permutation of the
            world-steps, each minibatch whole world-steps until it holds ``batch_size`` rows (at most
            ``batch_size + D - 1``), so that each world-step's drones are in one minibatch (its global
            state computed once for all of them).
            Both draw from NumPy's global stream, as SB3 does (``PPO(seed=...)`` seeds it).
        """
        if minibatch not in MINIBATCHES:
            raise ValueError(f"minibatch={minibatch!r} is unknown: allowed {', '.join(MINIBATCHES)}")
        p = self._prepare()
        total = self._active_count
        batch_size = total if batch_size is None else batch_size
        if minibatch == "rows":
            order = th.from_numpy(np.random.permutation(total))  # noqa: NPY002 - SB3's stream
            for start in range(0, total, batch_size):
                rows = order[start : start + batch_size]
                state_rows, index = th.unique(p["world_step"].index_select(0, rows), return_inverse=True)
                yield self._world_step_samples(rows, state_rows, index)
            return
        counts = p["counts"].numpy()
        drawn = np.random.permutation(len(counts))  # noqa: NPY002 - SB3's stream; world-step ids
        drawn = drawn[counts[drawn] > 0]
        lengths = counts[drawn]
        ends = np.cumsum(lengths)  # rows of the epoch up to each drawn world-step's last
        first = np.cumsum(counts) - counts  # each world-step's first row in by_world_step
        # Row j of the epoch is row j - (its world-step's first row in the epoch) of its world-step.
        order = np.repeat(first[drawn] - (ends - lengths), lengths) + np.arange(total)
        rows_all = p["by_world_step"].index_select(0, th.from_numpy(order))
        start_row, start = 0, 0
        while start_row < total:
            # Whole world-steps until the minibatch holds batch_size rows (the last one: what is left).
            stop = min(int(np.searchsorted(ends, start_row + batch_size, side="left")) + 1, len(drawn))
            end_row = int(ends[stop - 1])
            index = np.repeat(np.arange(stop - start), lengths[start:stop])
            yield self._world_step_samples(
                rows_all[start_row:end_row], th.from_numpy(drawn[start:stop]), th.from_numpy(index)
            )
            start_row, start = end_row, stop

    def _world_step_samples(
        self, rows: th.Tensor, state_rows: th.Tensor, index: th.Tensor
    ) -> WorldStepSamples:
        """The minibatch of active rows ``rows`` whose world-steps are ``state_rows`` (``index``: each
        row's position in ``state_rows``)."""
        # index_select, not tensor[rows]: the same rows, gathered 5-8x faster on the CPU (a row copy per
        # index instead of advanced indexing's element-wise iterator).
        p = self._prepared
        assert p is not None
        return WorldStepSamples(
            p["local"].index_select(0, rows),
            p["state"].index_select(0, state_rows),
            index,
            p["actions"].index_select(0, rows).float(),
            p["values"].index_select(0, rows).flatten(),
            p["log_probs"].index_select(0, rows).flatten(),
            p["advantages"].index_select(0, rows).flatten(),
            p["returns"].index_select(0, rows).flatten(),
        )
