"""The multi-agent herding environment: the paper's observations, rewards and terminations.

- :class:`HerdingEnvCore`: the batched core, ``W`` worlds x ``D`` drone slots, in NumPy.
- :class:`HerdingVecEnv`: an SB3 ``VecEnv``, every drone slot one sub-environment (shared policy).
- :class:`HerdingParallelEnv`: a PettingZoo ``ParallelEnv``, one agent per flying drone.
- :func:`env_config`: the :class:`HerdingEnvConfig` of a composed Hydra config.
- :mod:`herdctl.env.rewards`: the reward functions, paper eq. (2)-(7).

The two adaptors are imported on first use, so that ``import herdctl.env`` needs neither SB3 (torch) nor
PettingZoo.
"""

from __future__ import annotations

from typing import Any

from herdctl.env.config import (
    HerdingEnvConfig,
    ObservationConfig,
    RewardConfig,
    TaskConfig,
    TerminationConfig,
    env_config,
    task_config,
)
from herdctl.env.core import HerdingEnvCore, StepResult
from herdctl.env.layout import Layout, Slice, describe, observation_layout, state_layout
from herdctl.env.reward_model import TERM_NAMES
from herdctl.env.terminations import ENDINGS

__all__ = [
    "ENDINGS",
    "TERM_NAMES",
    "HerdingEnvConfig",
    "HerdingEnvCore",
    "HerdingParallelEnv",
    "HerdingVecEnv",
    "Layout",
    "ObservationConfig",
    "RewardConfig",
    "Slice",
    "StepResult",
    "TaskConfig",
    "TerminationConfig",
    "describe",
    "env_config",
    "observation_layout",
    "state_layout",
    "task_config",
]


def __getattr__(name: str) -> Any:
    if name == "HerdingVecEnv":
        from herdctl.env.vec_env import HerdingVecEnv

        return HerdingVecEnv
    if name == "HerdingParallelEnv":
        from herdctl.env.parallel_env import HerdingParallelEnv

        return HerdingParallelEnv
    raise AttributeError(f"module 'herdctl.env' has no attribute {name!r}")
