"""A trained policy as a :class:`Controller`: the shared actor on each drone's own observation.

Decentralised execution: each drone's action comes from its own local observation (paper eq. 8) through
the actor alone; the centralised critic, and the global state it reads, are not used. Actions are the
Gaussian's mean (deterministic), mapped to velocity as the environment maps them
(:meth:`herdctl.env.HerdingEnvCore.command`).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import torch as th

from herdctl.control.base import Controller
from herdctl.env import HerdingEnvCore
from herdctl.errors import HerdctlError
from herdctl.tracking.checkpoint import CheckpointError, check_layout, load_ppo, read_state
from herdctl.world import HerdingWorld


def actor_of(policy: Any) -> th.nn.Sequential:
    """The actor of a herdctl policy (:class:`herdctl.train.policy.SharedActorCentralCriticPolicy`, or any
    SB3 ``ActorCriticPolicy``): its ``mlp_extractor.policy_net`` then ``action_net``, which map ``(N,
    obs_size)`` local observations to ``(N, 2)`` action means. The modules are the policy's own, not copies.
    """
    return th.nn.Sequential(policy.mlp_extractor.policy_net, policy.action_net)


class LearnedController(Controller):
    """Drives the drones of ``core`` with a trained actor.

    :param actor: maps ``(N, obs_size)`` local observations to ``(N, 2)`` action means.
    :param core: the environment whose observations the actor reads (``core.obs`` after each reset/step).
    """

    def __init__(self, actor: th.nn.Module, core: HerdingEnvCore) -> None:
        self.actor = actor.eval()
        self.core = core
        self.max_speed = core.config.world.env.drone.max_speed

    @classmethod
    def from_checkpoint(cls, path: str | Path, core: HerdingEnvCore) -> LearnedController:
        """The actor of a herdctl checkpoint; a clear error if its observation layout is not the core's."""
        check_layout(path, read_state(path), core.layout, "evaluate it with its own env/obs config")
        model = load_ppo(path)
        if model.action_space.shape != (2,):
            raise CheckpointError(
                f"checkpoint {path} has actions of shape {model.action_space.shape}: expected (2,)"
            )
        return cls(actor_of(model.policy), core)

    def reset(self, world: HerdingWorld, worlds: np.ndarray | None = None) -> None:
        """The actor keeps no memory of its own (its action buffer is part of the observation)."""

    def act(self, world: HerdingWorld) -> np.ndarray:
        if world is not self.core.world:
            raise HerdctlError("a LearnedController acts on the world of the core it was built for")
        obs = self.core.obs.reshape(-1, self.core.obs_size)
        with th.no_grad():
            mean = self.actor(th.as_tensor(obs)).numpy()
        actions = np.clip(mean, -1.0, 1.0).reshape(self.core.n_worlds, self.core.n_slots, 2)
        return self.max_speed * self.core.command(actions)
