"""The SB3 adaptor: a ``VecEnv`` of ``W`` worlds x ``D`` drone slots, every drone slot one sub-environment.

Slot ``i`` is drone ``i % D`` of world ``i // D``, so one SB3 policy is a policy shared by all drones
(MAPPO-style parameter sharing, FACTS section 5). It keeps SB3's VecEnv contract: ``step`` returns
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
- :attr:`last_endings`: name -> ``(W,)`` bool, how each world's episode ended in the last step.
- :meth:`set_task`: switch reward weights, terminations, episode length and drone counts (curriculum).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, NamedTuple

import numpy as np
from gymnasium import spaces
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvIndices, VecEnvStepReturn

from herdctl import metrics
from herdctl.env.config import HerdingEnvConfig, TaskConfig
from herdctl.env.core import HerdingEnvCore
from herdctl.env.layout import Layout, concatenate
from herdctl.env.terminations import FAILURES, end_reason


class TerminalSnapshot(NamedTuple):
    """The last state of the episodes that ended in a step, taken before their worlds reset.

    Attributes:
        worlds: ``(k,)`` indices of the worlds whose episode ended.
        reasons: ``(k,)`` how each ended (a name of :data:`herdctl.env.terminations.ENDINGS`).
        failed: ``(k,)`` True where a failure (not the time limit or a success) ended it.
        drone_xy: ``(k, D, 2)`` final drone positions, m.
        cattle_xy: ``(k, n, 2)`` final cow positions, m.
        drone_mask: ``(k, D)`` the drones that flew.
        effectiveness: ``(k,)`` final effectiveness, % (0 where a collision ended the episode).
    """

    worlds: np.ndarray
    reasons: tuple[str, ...]
    failed: np.ndarray
    drone_xy: np.ndarray
    cattle_xy: np.ndarray
    drone_mask: np.ndarray
    effectiveness: np.ndarray


class HerdingVecEnv(VecEnv):
    """SB3 ``VecEnv`` over a :class:`HerdingEnvCore` of ``n_worlds`` worlds.

    Args:
        config: the environment config.
        n_worlds: worlds ``W``; ``num_envs = W * drones.max``.
        seed: experiment seed (``seed(s)`` then ``reset()`` restarts the scenario sequence from ``s``).
        global_state_in_obs: append each slot's world's global state to its observation (for a policy
            whose actor reads only the first :attr:`actor_obs_dim` values).
    """

    render_mode = None

    def __init__(
        self, config: HerdingEnvConfig, n_worlds: int, seed: int = 0, global_state_in_obs: bool = False
    ) -> None:
        self.core = HerdingEnvCore(config, n_worlds, seed)
        self.n_worlds = n_worlds
        self.n_slots = self.core.n_slots
        self.global_state_in_obs = global_state_in_obs
        self.actor_obs_dim = self.core.obs_size
        lay = self.core.layout
        self.active_flag_index: int | None = lay["active"].offset if "active" in lay else None
        self.slot_layout: Layout = (
            concatenate("slot observation", lay, self.core.state_layout, "state/")
            if global_state_in_obs
            else lay
        )
        self._slot_obs = np.zeros((n_worlds, self.n_slots, self.slot_layout.size), dtype=np.float32)
        observation_space = spaces.Box(-1.0, 1.0, (self.slot_layout.size,), dtype=np.float32)
        action_space = spaces.Box(-1.0, 1.0, (2,), dtype=np.float32)
        super().__init__(n_worlds * self.n_slots, observation_space, action_space)
        self.state_space = spaces.Box(-1.0, 1.0, (self.core.state_size,), dtype=np.float32)
        self._actions: np.ndarray | None = None
        self._pending_seed: int | None = None
        self.reward_terms: dict[str, np.ndarray] = {}
        self.last_endings: dict[str, np.ndarray] = {}
        self.last_terminal: TerminalSnapshot | None = None

    # -- herdctl extras --------------------------------------------------------------------------------------
    @property
    def layout(self) -> Layout:
        """The actor observation's layout (paper eq. 8), the first :attr:`actor_obs_dim` values of a slot."""
        return self.core.layout

    @property
    def state_layout(self) -> Layout:
        """The global-state layout."""
        return self.core.state_layout

    @property
    def active_mask(self) -> np.ndarray:
        """``(W*D,)`` bool, the slots with a flying drone in the last returned observations."""
        return self.core.active_mask.reshape(-1).copy()

    def global_state(self) -> np.ndarray:
        """``(W*D, state_size)`` float32: every slot gets its world's global state (critic input)."""
        return np.repeat(self.core.global_state(), self.n_slots, axis=0)

    def world_global_state(self) -> np.ndarray:
        """``(W, state_size)`` float32, one global state per world."""
        return self.core.global_state()

    @property
    def task(self) -> TaskConfig:
        return self.core.task

    def set_task(self, task: TaskConfig) -> None:
        """Switch to another task (curriculum level); see :meth:`HerdingEnvCore.set_task`."""
        self.core.set_task(task)

    # -- SB3 VecEnv contract ---------------------------------------------------------------------------------
    def seed(self, seed: int | None = None) -> Sequence[int | None]:
        """Use ``seed`` for every world from the next :meth:`reset` (scenarios derive from it); None keeps
        the current seed, so that an episode sequence is never drawn from outside the seed."""
        if seed is not None:
            self._pending_seed = int(seed)
        return [
            self._pending_seed if self._pending_seed is not None else self.core.world.seed
        ] * self.num_envs

    def reset(self) -> np.ndarray:
        if self._pending_seed is not None:
            self.core.seed(self._pending_seed)
            self._pending_seed = None
        self._reset_seeds()
        self._reset_options()
        self.core.reset()
        self.reset_infos = [{} for _ in range(self.num_envs)]
        self._compose()
        return self._slot_obs.reshape(self.num_envs, -1).copy()

    def _compose(self, worlds: np.ndarray | None = None) -> None:
        """Write the slot observations of ``worlds`` (default all) from the core's current state."""
        if not self.global_state_in_obs:
            if worlds is None:
                self._slot_obs[...] = self.core.obs
            else:
                self._slot_obs[worlds] = self.core.obs[worlds]
            return
        o = self.actor_obs_dim
        idx = slice(None) if worlds is None else worlds
        block = self._slot_obs[idx]
        block[:, :, :o] = self.core.obs[idx]
        block[:, :, o:] = self.core.global_state(worlds)[:, None, :]
        block[np.nonzero(~self.core.active_mask[idx])] = 0.0
        if worlds is not None:
            self._slot_obs[worlds] = block

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions)

    def step_wait(self) -> VecEnvStepReturn:
        if self._actions is None:
            raise RuntimeError("step_wait() without step_async()")
        result = self.core.step(self._actions.reshape(self.n_worlds, self.n_slots, 2))
        self._actions = None
        d = self.n_slots
        ended = result.terminated | result.truncated
        dones = np.repeat(ended, d)
        infos: list[dict[str, Any]] = [{} for _ in range(self.num_envs)]
        self.reward_terms = {name: term.reshape(-1) for name, term in result.terms.items()}
        self.last_endings = result.endings
        done_worlds = np.flatnonzero(ended)
        self._compose()
        self.last_terminal = None
        if done_worlds.size:
            self.last_terminal = self._snapshot(done_worlds, result.endings)
            terminal_obs = self._slot_obs[done_worlds].copy()
            terminal_state = self.core.global_state(done_worlds)
            for j, w in enumerate(done_worlds):
                truncated = bool(result.truncated[w])
                reason = end_reason(result.endings, int(w))
                for s in range(d):
                    infos[w * d + s] = {
                        "terminal_observation": terminal_obs[j, s],
                        "TimeLimit.truncated": truncated,
                        "terminal_global_state": terminal_state[j],
                        "episode_end": reason,
                    }
            self.core.reset(done_worlds)
            self._compose(done_worlds)
        return self._slot_obs.reshape(self.num_envs, -1).copy(), result.reward.reshape(-1), dones, infos

    def _snapshot(self, worlds: np.ndarray, endings: dict[str, np.ndarray]) -> TerminalSnapshot:
        w = self.core.world
        reasons = tuple(end_reason(endings, int(i)) or "time_limit" for i in worlds)
        failed = np.logical_or.reduce([endings[name][worlds] for name in FAILURES])
        drones, cows, mask = w.drone_pos[worlds], w.cattle_pos[worlds], w.drone_mask[worlds]  # copies
        effectiveness = np.where(endings["collision"][worlds], 0.0, metrics.effectiveness(drones, cows, mask))
        return TerminalSnapshot(worlds, reasons, failed, drones, cows, mask, effectiveness)

    def close(self) -> None:
        self.core.close()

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
