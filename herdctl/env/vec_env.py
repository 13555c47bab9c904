"""The SB3 adaptor: a ``VecEnv`` of ``W`` worlds x ``D`` drone slots, every drone slot one sub-environment.

Slot ``i`` is drone ``i % D`` of world ``i // D``, so one SB3 policy is a policy shared by all drones
(MAPPO-style parameter sharing, docs/facts.md section 5). It keeps SB3's VecEnv contract: ``step`` returns
``(obs (W*D, obs_size) float32, rewards (W*D,) float32, dones (W*D,) bool, infos)``; a world whose episode
ended is reset at once, all its slots done, and each of their infos holds ``terminal_observation``,
``TimeLimit.truncated`` (True for the time limit, False for a termination), ``terminal_global_state`` and
``episode_end`` (the ending's name).

For a trainer, beyond SB3's contract (all reachable through SB3's VecEnv wrappers by attribute):

- :attr:`active_mask` ``(W*D,)`` bool: which slots hold a flying drone in the observations last returned
  (constant within an episode, so it is also the mask of the next step's transition). Padded slots have an
  all-zero observation and zero reward; mask them out of the loss. The same flag is in each observation at
  :attr:`active_flag_index` (1 flies, 0 padded), so a rollout buffer can read it from what it stores.
- :meth:`global_state` ``(W*D, state_size)``: each slot's world's global state, for a centralised critic.
  With ``global_state_in_obs=True`` each slot's observation is ``[actor observation | global state]``
  (:attr:`slot_layout`): the actor must read only the first :attr:`actor_obs_dim` values (as
  :class:`herdctl.train.policy.SharedActorCentralCriticPolicy` does), the critic may read all, and the
  terminal observation carries the terminal global state for bootstrapping at the time limit.
- :attr:`reward_terms`: name -> ``(W*D,)`` every unweighted reward term of the last step.
- :attr:`last_reward`: ``(W*D,)`` the reward of the last step as the environment gave it, before any
  wrapper (return normalisation, time-limit bootstrapping) changed it: what an episode's return sums.
- :attr:`last_endings`: name -> ``(W,)`` bool, how each world's episode ended in the last step.
- :meth:`set_task`: switch reward weights, terminations, episode length and drone counts (curriculum).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from gymnasium import spaces
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvIndices, VecEnvStepReturn

from herdctl.env.config import HerdingEnvConfig, TaskConfig
from herdctl.env.core import HerdingEnvCore
from herdctl.env.layout import Layout, concatenate, observation_layout, state_layout
from herdctl.env.reward_model import RewardModel
from herdctl.env.shards import (
    EnvShard,
    RemoteShard,
    ShardStep,
    TerminalSnapshot,
    call_all,
    gather,
    make_shards,
    scatter,
)

__all__ = ["HerdingVecEnv", "TerminalSnapshot"]


class HerdingVecEnv(VecEnv):
    """SB3 ``VecEnv`` over ``n_worlds`` herding worlds (:class:`HerdingEnvCore`), optionally in shards.

    :param config: the environment config.
    :param n_worlds: worlds ``W``; ``num_envs = W * drones.max``.
    :param seed: experiment seed (``seed(s)`` then ``reset()`` restarts the scenario sequence from ``s``).
    :param global_state_in_obs: append each slot's world's global state to its observation (for a policy
        whose actor reads only the first :attr:`actor_obs_dim` values).
    :param processes: step the worlds in this many shards at once, all but the first in worker processes
        (:mod:`herdctl.env.shards`; the same episodes bit for bit). Call :meth:`close` to end them.
    :param local_share: the share of the worlds this process steps itself when ``processes > 1`` (default an
        even share; less when this process has other work, such as a policy's forward pass, per step).
    """

    render_mode = None

    def __init__(
        self,
        config: HerdingEnvConfig,
        n_worlds: int,
        seed: int = 0,
        global_state_in_obs: bool = False,
        processes: int = 1,
        local_share: float | None = None,
    ) -> None:
        if processes < 1:
            raise ValueError(f"processes={processes} must be >= 1")
        config.validate()
        self.config = config
        self.n_worlds = n_worlds
        self.n_slots = config.world.drones.max
        self.global_state_in_obs = global_state_in_obs
        lay = observation_layout(config.obs, config.world)
        self._layout = lay
        self._state_layout = state_layout(config.world, config.obs)
        self.actor_obs_dim = lay.size
        self.active_flag_index: int | None = lay["active"].offset if "active" in lay else None
        self.slot_layout: Layout = (
            concatenate("slot observation", lay, self._state_layout, "state/") if global_state_in_obs else lay
        )
        self._slot_obs, self._shards = make_shards(
            config, n_worlds, seed, self.slot_layout.size, global_state_in_obs, processes, local_share
        )
        self._local: EnvShard = self._shards[0]  # type: ignore[assignment]
        self._spans = [(shard.first, shard.first + shard.count) for shard in self._shards]
        self._seed = seed
        self._episodes_started = np.zeros(n_worlds, dtype=np.int64)
        self._task = config.task
        observation_space = spaces.Box(-1.0, 1.0, (self.slot_layout.size,), dtype=np.float32)
        action_space = spaces.Box(-1.0, 1.0, (2,), dtype=np.float32)
        super().__init__(n_worlds * self.n_slots, observation_space, action_space)
        self.state_space = spaces.Box(-1.0, 1.0, (self._state_layout.size,), dtype=np.float32)
        self._actions: np.ndarray | None = None
        self._pending_seed: int | None = None
        self._closed = False
        self._out_of_step = False  # a step failed after some shards had stepped
        self.reward_terms: dict[str, np.ndarray] = {}
        self.last_reward = np.zeros(self.num_envs, dtype=np.float32)
        self.last_endings: dict[str, np.ndarray] = {}
        self.last_terminal: TerminalSnapshot | None = None

    # -- herdctl extras --------------------------------------------------------------------------------------
    @property
    def processes(self) -> int:
        """Shards stepping at once (1: every world in this process)."""
        return len(self._shards)

    @property
    def core(self) -> HerdingEnvCore:
        """The :class:`HerdingEnvCore` of every world; only an unsharded environment has one."""
        if len(self._shards) > 1:
            raise AttributeError(
                f"this HerdingVecEnv steps its worlds in {len(self._shards)} processes and has no single core"
            )
        return self._local.core

    @property
    def layout(self) -> Layout:
        """The actor observation's layout (paper eq. 8), the first :attr:`actor_obs_dim` values of a slot."""
        return self._layout

    @property
    def state_layout(self) -> Layout:
        """The global-state layout."""
        return self._state_layout

    @property
    def reward_model(self) -> RewardModel:
        """The current task's :class:`RewardModel` (the same in every shard)."""
        return self._local.core.reward_model

    @property
    def active_mask(self) -> np.ndarray:
        """``(W*D,)`` bool, the slots with a flying drone in the last returned observations."""
        return np.concatenate(call_all(self._shards, "active_mask")).reshape(-1)

    @property
    def episodes_started(self) -> np.ndarray:
        """``(W,)`` episodes each world has started, as of the last whole step (the scenario counter a
        checkpoint saves). Counted here, as the shards count theirs, so that it can be read without asking
        the workers: after Ctrl-C a worker may be mid-step."""
        return self._episodes_started.copy()

    def set_episodes_started(self, counts: np.ndarray | Sequence[int] | int) -> None:
        """Restore :attr:`episodes_started` (resume), before the next :meth:`reset`. A seed still pending
        (SB3 seeds the env when it builds a model) is applied first: applied at the reset, it would zero the
        counters again and replay the seed's first scenarios."""
        self._apply_pending_seed()
        counts = np.broadcast_to(np.asarray(counts, dtype=np.int64), (self.n_worlds,)).copy()
        scatter(self._shards, "set_episodes_started", [(counts[a:b],) for a, b in self._spans])
        self._episodes_started = counts

    def get_state(self) -> dict[str, np.ndarray] | None:
        """Every world's episode in progress (:meth:`HerdingEnvCore.get_state`, the shards' joined along the
        world axis, so that it restores into any number of processes), or None before the first reset. Call
        it between steps (never between ``step_async`` and ``step_wait``).

        :raises herdctl.world.drones.StateNotRestorable: the drone backend's state cannot be captured.
        """
        parts = call_all(self._shards, "get_state")
        if any(part is None for part in parts):
            return None
        return {name: np.concatenate([part[name] for part in parts]) for name in parts[0]}

    def set_state(self, state: dict[str, np.ndarray]) -> None:
        """Continue every world's episode from :meth:`get_state`'s result (after any pending seed is applied,
        as :meth:`set_episodes_started` does); the next :meth:`step_async` goes on from there, no reset."""
        self._apply_pending_seed()
        counts = np.asarray(state["episodes_started"], dtype=np.int64)
        if counts.shape != (self.n_worlds,):
            raise ValueError(
                f"environment state of {counts.size} worlds: this environment has {self.n_worlds}"
            )
        scatter(self._shards, "set_state", [({k: v[a:b] for k, v in state.items()},) for a, b in self._spans])
        self._episodes_started = counts.copy()

    def frame(self, world: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """World ``world``'s drone positions ``(D, 2)``, cow positions ``(n, 2)`` and drone mask, copied."""
        for shard, (a, b) in zip(self._shards, self._spans, strict=True):
            if a <= world < b:
                return shard.call("frame", world - a)
        raise IndexError(f"world {world} is not in 0..{self.n_worlds - 1}")

    def global_state(self) -> np.ndarray:
        """``(W*D, state_size)`` float32: every slot gets its world's global state (critic input)."""
        return np.repeat(self.world_global_state(), self.n_slots, axis=0)

    def world_global_state(self) -> np.ndarray:
        """``(W, state_size)`` float32, one global state per world."""
        return np.concatenate(call_all(self._shards, "global_state"))

    @property
    def task(self) -> TaskConfig:
        return self._task

    def set_task(self, task: TaskConfig) -> None:
        """Switch to another task (curriculum level); see :meth:`HerdingEnvCore.set_task`."""
        call_all(self._shards, "set_task", task)
        self._task = task

    # -- SB3 VecEnv contract ---------------------------------------------------------------------------------
    def seed(self, seed: int | None = None) -> Sequence[int | None]:
        """Use ``seed`` for every world from the next :meth:`reset` (scenarios derive from it); None keeps
        the current seed, so that an episode sequence is never drawn from outside the seed."""
        if seed is not None:
            self._pending_seed = int(seed)
        return [self._pending_seed if self._pending_seed is not None else self._seed] * self.num_envs

    def _apply_pending_seed(self) -> None:
        if self._pending_seed is not None:
            call_all(self._shards, "seed", self._pending_seed)
            self._seed = self._pending_seed
            self._pending_seed = None
            self._episodes_started[:] = 0

    def reset(self) -> np.ndarray:
        self._apply_pending_seed()
        self._reset_seeds()
        self._reset_options()
        call_all(self._shards, "reset")
        self._episodes_started += 1
        self.reset_infos = [{} for _ in range(self.num_envs)]
        return self._slot_obs.reshape(self.num_envs, -1).copy()

    def step_async(self, actions: np.ndarray) -> None:
        if self._out_of_step:
            raise RuntimeError(
                "a step failed part-way, after some shards had stepped: the worlds are out of step; "
                "make a new environment"
            )
        actions = np.asarray(actions)
        if actions.size != self.num_envs * 2 or not np.isfinite(actions).all():
            # Checked here, before any shard steps (each would refuse them, but only after the others ran).
            raise ValueError(
                f"actions of shape {actions.shape}: expected ({self.num_envs}, 2) finite values in [-1, 1]"
            )
        if len(self._shards) > 1:  # the workers start now; shard 0 steps in step_wait
            a = actions.reshape(self.n_worlds, self.n_slots, 2)
            for shard, (lo, hi) in zip(self._shards[1:], self._spans[1:], strict=True):
                assert isinstance(shard, RemoteShard)
                shard.send("step", a[lo:hi])
        self._actions = actions

    def step_wait(self) -> VecEnvStepReturn:
        if self._actions is None:
            raise RuntimeError("step_wait() without step_async()")
        a = self._actions.reshape(self.n_worlds, self.n_slots, 2)
        self._actions = None
        lo, hi = self._spans[0]
        try:
            parts = gather(self._shards, lambda: self._local.step(a[lo:hi]))
        except BaseException:
            self._out_of_step = len(self._shards) > 1
            raise
        return self._merge(parts)

    def _merge(self, parts: list[ShardStep]) -> VecEnvStepReturn:
        d = self.n_slots
        one = len(parts) == 1
        joined = (lambda xs: xs[0]) if one else np.concatenate
        ended = joined([p.ended for p in parts])
        reward = joined([p.reward for p in parts]).reshape(-1)
        self.last_reward = reward
        self.reward_terms = {n: joined([p.terms[n] for p in parts]).reshape(-1) for n in parts[0].terms}
        self.last_endings = {name: joined([p.endings[name] for p in parts]) for name in parts[0].endings}
        ends = [p for p in parts if p.terminal is not None]
        infos: list[dict[str, Any]] = [{} for _ in range(self.num_envs)]
        self.last_terminal = None
        if ends:
            snapshots = [p.terminal for p in ends if p.terminal is not None]
            terminal = snapshots[0] if len(snapshots) == 1 else TerminalSnapshot.join(snapshots)
            self.last_terminal = terminal
            self._episodes_started[terminal.worlds] += 1
            terminal_obs = np.concatenate([p.terminal_obs for p in ends])
            terminal_state = np.concatenate([p.terminal_state for p in ends])
            truncated = joined([p.truncated for p in parts])
            for j, w in enumerate(terminal.worlds):
                trunc = bool(truncated[w])
                reason = terminal.reasons[j]
                for s in range(d):
                    infos[w * d + s] = {
                        "terminal_observation": terminal_obs[j, s],
                        "TimeLimit.truncated": trunc,
                        "terminal_global_state": terminal_state[j],
                        "episode_end": reason,
                    }
        dones = np.repeat(ended, d)
        return self._slot_obs.reshape(self.num_envs, -1).copy(), reward, dones, infos

    def close(self) -> None:
        """End the worker processes (if any) and the physics backends; safe to call twice."""
        if self._closed:
            return
        self._closed = True
        for shard in self._shards:
            shard.close()

    # Attributes and methods are shared by all slots: one value or one call, repeated per index.
    def _count(self, indices: VecEnvIndices) -> int:
        if indices is None:
            return self.num_envs
        if isinstance(indices, int):
            return 1
        return len(list(indices))

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        return [getattr(self, attr_name)] * self._count(indices)

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        setattr(self, attr_name, value)

    def env_method(
        self, method_name: str, *method_args: Any, indices: VecEnvIndices = None, **method_kwargs: Any
    ) -> list[Any]:
        result = getattr(self, method_name)(*method_args, **method_kwargs)
        return [result] * self._count(indices)

    def env_is_wrapped(self, wrapper_class: type, indices: VecEnvIndices = None) -> list[bool]:
        return [False] * self._count(indices)
