"""A trained policy as a :class:`Controller`: the shared actor on each drone's own observation.

Decentralised execution: each drone's action comes from its own local observation (paper eq. 8) through
the actor alone; the centralised critic, and the global state it reads, are not used. Actions are the
Gaussian's mean (deterministic), mapped to velocity as the environment maps them
(:meth:`herdctl.env.HerdingEnvCore.command`).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch as th

from herdctl.control.base import Controller
from herdctl.env import HerdingEnvCore
from herdctl.errors import HerdctlError
from herdctl.world import HerdingWorld


class LearnedController(Controller):
    """Drives the drones of ``core`` with a trained actor.

    Args:
        actor: maps ``(N, obs_size)`` local observations to ``(N, 2)`` action means.
        core: the environment whose observations the actor reads (``core.obs`` after each reset/step).
    """

    def __init__(self, actor: th.nn.Module, core: HerdingEnvCore) -> None:
        self.actor = actor.eval()
        self.core = core
        self.max_speed = core.config.world.env.drone.max_speed

    @classmethod
    def from_checkpoint(cls, path: str | Path, core: HerdingEnvCore) -> LearnedController:
        """The actor of a herdctl checkpoint; a clear error if its observation layout is not the core's."""
        from stable_baselines3 import PPO

        from herdctl.train.checkpoint import CheckpointError, read_state

        state = read_state(path)
        saved = [(s["name"], s["offset"], s["length"]) for s in state.get("observation_layout", [])]
        current = [(s.name, s.offset, s.length) for s in core.layout]
        if saved != current:
            differ = next(
                (f"{a} vs {b}" for a, b in zip(saved, current, strict=False) if a != b),
                f"{len(saved)} slices vs {len(current)}",
            )
            raise CheckpointError(
                f"checkpoint {path} was trained on another observation layout ({differ}; "
                f"checkpoint {sum(s[2] for s in saved)} values, this config {core.obs_size}): "
                "evaluate it with its own env/obs config"
            )
        try:
            model = PPO.load(path, device="cpu")
        except Exception as exc:  # SB3 raises many kinds for a damaged archive
            raise CheckpointError(f"checkpoint {path} cannot be loaded: {type(exc).__name__}: {exc}") from exc
        if model.action_space.shape != (2,):
            raise CheckpointError(
                f"checkpoint {path} has actions of shape {model.action_space.shape}: expected (2,)"
            )
        policy = model.policy
        actor = th.nn.Sequential(policy.mlp_extractor.policy_net, policy.action_net)
        return cls(actor, core)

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
