"""MAPPO-style actor-critic for SB3: one actor shared by all drones, a centralised critic.

Every VecEnv slot is one drone, so one SB3 policy is a policy shared by all drones (parameter sharing,
FACTS section 5). The slot's observation is ``[local observation | global state]``: the actor reads only the
first ``actor_obs_dim`` values (the drone's own local view, paper eq. 8), the critic reads all of it (the
drone's view plus the global state), which is what centralised training with decentralised execution
means. At execution time only the local slice is needed.
"""

from __future__ import annotations

from typing import Any

import torch as th
from gymnasium import spaces
from stable_baselines3.common.policies import ActorCriticPolicy
from torch import nn


def _mlp(in_dim: int, sizes: list[int], activation: type[nn.Module]) -> tuple[nn.Sequential, int]:
    layers: list[nn.Module] = []
    for size in sizes:
        layers += [nn.Linear(in_dim, size), activation()]
        in_dim = size
    return nn.Sequential(*layers), in_dim


class CentralisedMlpExtractor(nn.Module):
    """SB3's ``MlpExtractor`` contract with an actor that sees only the local slice of the features.

    Args:
        feature_dim: length of ``[local | global]``.
        actor_obs_dim: length of the local slice, the actor's whole input.
        net_arch: ``dict(pi=[...], vf=[...])`` or one list for both.
        activation_fn: hidden-layer activation.
    """

    def __init__(
        self,
        feature_dim: int,
        actor_obs_dim: int,
        net_arch: list[int] | dict[str, list[int]],
        activation_fn: type[nn.Module],
    ) -> None:
        super().__init__()
        if not 0 < actor_obs_dim <= feature_dim:
            raise ValueError(f"actor_obs_dim={actor_obs_dim} must be in (0, {feature_dim}]")
        pi_sizes = net_arch.get("pi", []) if isinstance(net_arch, dict) else list(net_arch)
        vf_sizes = net_arch.get("vf", []) if isinstance(net_arch, dict) else list(net_arch)
        self.actor_obs_dim = actor_obs_dim
        self.policy_net, self.latent_dim_pi = _mlp(actor_obs_dim, pi_sizes, activation_fn)
        self.value_net, self.latent_dim_vf = _mlp(feature_dim, vf_sizes, activation_fn)

    def forward(self, features: th.Tensor) -> tuple[th.Tensor, th.Tensor]:
        return self.forward_actor(features), self.forward_critic(features)

    def forward_actor(self, features: th.Tensor) -> th.Tensor:
        return self.policy_net(features[..., : self.actor_obs_dim])

    def forward_critic(self, features: th.Tensor) -> th.Tensor:
        return self.value_net(features)


class SharedActorCentralCriticPolicy(ActorCriticPolicy):
    """An ``ActorCriticPolicy`` whose actor reads the first ``actor_obs_dim`` observation values only.

    Args:
        actor_obs_dim: length of the local observation at the front of each slot's observation.
        *args, **kwargs: as for SB3's ``ActorCriticPolicy`` (``net_arch``, ``activation_fn``, ...).
    """

    def __init__(
        self,
        observation_space: spaces.Space,
        action_space: spaces.Space,
        lr_schedule: Any,
        *args: Any,
        actor_obs_dim: int,
        **kwargs: Any,
    ) -> None:
        self.actor_obs_dim = actor_obs_dim
        super().__init__(observation_space, action_space, lr_schedule, *args, **kwargs)

    def act(self, obs: th.Tensor) -> tuple[th.Tensor, th.Tensor]:
        """Sampled actions and their log-probabilities for ``obs``, from the actor alone (the rollout loop
        values the observations separately, while the environment steps)."""
        features = self.extract_features(obs, self.pi_features_extractor)
        distribution = self._get_action_dist_from_latent(self.mlp_extractor.forward_actor(features))
        actions = distribution.get_actions()
        return actions, distribution.log_prob(actions)

    def _build_mlp_extractor(self) -> None:
        self.mlp_extractor = CentralisedMlpExtractor(
            self.features_dim, self.actor_obs_dim, self.net_arch, self.activation_fn
        ).to(self.device)

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data["actor_obs_dim"] = self.actor_obs_dim
        return data
