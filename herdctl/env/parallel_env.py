"""The PettingZoo adaptor: one herding world as a ``ParallelEnv``, one agent per flying drone.

- Agents: ``drone_0`` ... ``drone_{k-1}``, ``k`` drawn per episode in ``[drones.min, drones.max]`` (paper:
  4-12); possible agents ``drone_0`` ... ``drone_{drones.max - 1}``.
- Action: ``Box(-1, 1, (2,), float32)``, a planar velocity command, ``x env.drone.max_speed`` m/s (the
  mapping is in :mod:`herdctl.env.core`).
- Observation: ``Box(-1, 1, (obs_size,), float32)``, paper eq. (8), layout by ``herdctl env describe``.
- State: ``Box(-1, 1, (state_size,), float32)``, the global state for a centralised critic (:meth:`state`).

Episode ends are team-wide: a collision, isolation, centroid distance or altitude failure (or success)
terminates every agent, the time limit truncates every agent, and ``agents`` is then empty. Each agent's
info holds ``reward_terms`` (every unweighted term), ``shield`` (``changed``, ``change`` in m/s and
``infeasible``: what the safety shield did to its command) and, on the last step, ``episode_end``.
``reset(options={"scenario_id": i, "drone_count": k})`` plays a given scenario with a given drone count.
"""

from __future__ import annotations

import functools
from typing import Any

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv

from herdctl.env.config import HerdingEnvConfig, TaskConfig
from herdctl.env.core import HerdingEnvCore
from herdctl.env.terminations import end_reason


class HerdingParallelEnv(ParallelEnv):
    """PettingZoo ``ParallelEnv`` over a one-world :class:`HerdingEnvCore`.

    :param config: the environment config (default: the default config's, as ``herdctl train`` runs with no
        overrides: the ring reward, neighbour velocities, ``shield=drones``).
    :param seed: experiment seed; ``reset(seed=s)`` restarts the scenario sequence from ``s``.
    :param render_mode: only None (herdctl renders through its logs, not here).
    """

    metadata = {"name": "herdctl_herding_v0", "render_modes": [], "is_parallelizable": True}

    def __init__(self, config: HerdingEnvConfig | None = None, seed: int = 0, render_mode: str | None = None):
        if render_mode is not None:
            raise ValueError(f"render_mode={render_mode!r} is not supported: allowed None")
        self.render_mode = None
        self.core = HerdingEnvCore(config or HerdingEnvConfig(), 1, seed)
        self.possible_agents = [f"drone_{i}" for i in range(self.core.n_slots)]
        self._slot = {name: i for i, name in enumerate(self.possible_agents)}
        self.agents: list[str] = []
        self._observation_space = spaces.Box(-1.0, 1.0, (self.core.obs_size,), dtype=np.float32)
        self._action_space = spaces.Box(-1.0, 1.0, (2,), dtype=np.float32)
        self.state_space = spaces.Box(-1.0, 1.0, (self.core.state_size,), dtype=np.float32)

    @functools.cache  # noqa: B019 (one space object per agent, as PettingZoo asks)
    def observation_space(self, agent: str) -> spaces.Box:
        return self._observation_space

    @functools.cache  # noqa: B019
    def action_space(self, agent: str) -> spaces.Box:
        return self._action_space

    @property
    def task(self) -> TaskConfig:
        return self.core.task

    def set_task(self, task: TaskConfig) -> None:
        """Switch to another task (curriculum level); see :meth:`HerdingEnvCore.set_task`."""
        self.core.set_task(task)

    def reset(
        self, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, dict[str, Any]]]:
        if seed is not None:
            self.core.seed(seed)
        options = options or {}
        scenario = options.get("scenario_id")
        count = options.get("drone_count")
        obs = self.core.reset(
            scenario_ids=None if scenario is None else np.array([scenario]),
            drone_counts=None if count is None else np.array([count]),
        )
        k = int(self.core.active_mask[0].sum())
        self.agents = self.possible_agents[:k]
        return {a: obs[0, i].copy() for i, a in enumerate(self.agents)}, {a: {} for a in self.agents}

    def step(self, actions: dict[str, np.ndarray]):
        if not self.agents:
            return {}, {}, {}, {}, {}
        a = np.zeros((1, self.core.n_slots, 2))
        for agent, action in actions.items():
            if agent not in self.agents:
                raise KeyError(
                    f"action for {agent!r}, which is not flying: agents are {', '.join(self.agents)}"
                )
            a[0, self._slot[agent]] = action
        result = self.core.step(a)
        terminated = bool(result.terminated[0])
        truncated = bool(result.truncated[0])
        reason = end_reason(result.endings, 0)
        shield = self.core.world.shield_report
        obs, rewards, terms, truncs, infos = {}, {}, {}, {}, {}
        for agent in self.agents:
            i = self._slot[agent]
            obs[agent] = result.obs[0, i].copy()
            rewards[agent] = float(result.reward[0, i])
            terms[agent] = terminated
            truncs[agent] = truncated
            infos[agent] = {
                "reward_terms": {name: float(t[0, i]) for name, t in result.terms.items()},
                "shield": {
                    "changed": bool(shield.changed[0, i]),
                    "change": float(shield.change[0, i]),
                    "infeasible": bool(shield.infeasible[0, i]),
                },
            }
            if reason is not None:
                infos[agent]["episode_end"] = reason
        if terminated or truncated:
            self.agents = []
        return obs, rewards, terms, truncs, infos

    def state(self) -> np.ndarray:
        """The global state ``(state_size,)`` float32 of the world (critic input; agents never see it)."""
        return self.core.global_state()[0]

    def render(self) -> None:
        return None

    def close(self) -> None:
        self.core.close()
