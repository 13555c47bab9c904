"""MAPPO-style actor-critic for SB3: one actor shared by all drones, a centralised critic.

Every VecEnv slot is one drone, so one SB3 policy is a policy shared by all drones (parameter sharing,
docs/facts.md section 5). The slot's observation is ``[local observation | global state]``: the actor reads
only the first ``actor_obs_dim`` values (the drone's own local view, paper eq. 8), the critic reads all of it
(the drone's view plus the global state), which is what centralised training with decentralised execution
means. At execution time only the local slice is needed.

The global state is the same for every drone of a world-step, and so is the critic's first layer on it:
``W x + b = W_local x_local + (W_global s + b)``. The ``*_shared`` methods take each drone's local
observation, each world-step's global state once and the index of each drone's world-step, and compute
``W_global s + b`` once per world-step (the slow path, on ``[local | global]`` rows, computes it once per
drone: 31 % of the update's forward pass). Both read the same ``nn.Linear``, so checkpoints are the same
either way; the two give the same values up to float rounding (the sums run in another order).
"""

from __future__ import annotations

from typing import Any

import torch as th
import torch.nn.functional as F
from gymnasium import spaces
from stable_baselines3.common.policies import ActorCriticPolicy
from stable_baselines3.common.torch_layers import FlattenExtractor
from torch import nn


def _mlp(in_dim: int, sizes: list[int], activation: type[nn.Module]) -> tuple[nn.Sequential, int]:
    layers: list[nn.Module] = []
    for size in sizes:
        layers += [nn.Linear(in_dim, size), activation()]
        in_dim = size
    return nn.Sequential(*layers), in_dim


class CentralisedMlpExtractor(nn.Module):
    """SB3's ``MlpExtractor`` contract with an actor that sees only the local slice of the features.

    :param feature_dim: length of ``[local | global]``.
    :param actor_obs_dim: length of the local slice, the actor's whole input.
    :param net_arch: ``dict(pi=[...], vf=[...])`` or one list for both.
    :param activation_fn: hidden-layer activation.
    :param critic_zero_inputs: the last this many features start with zero weights in the critic's first
        layer, and the networks are drawn as for ``feature_dim - critic_zero_inputs`` features (no
        random draw for them): a critic input added by an option (``obs.critic_clocks``) leaves the
        initial networks, the initial values and the random streams after them as without it.
    """

    def __init__(
        self,
        feature_dim: int,
        actor_obs_dim: int,
        net_arch: list[int] | dict[str, list[int]],
        activation_fn: type[nn.Module],
        critic_zero_inputs: int = 0,
    ) -> None:
        super().__init__()
        if not 0 < actor_obs_dim <= feature_dim - critic_zero_inputs:
            raise ValueError(
                f"actor_obs_dim={actor_obs_dim} must be in (0, {feature_dim - critic_zero_inputs}] "
                f"({feature_dim} features, {critic_zero_inputs} of them zero-initialised critic inputs)"
            )
        pi_sizes = net_arch.get("pi", []) if isinstance(net_arch, dict) else list(net_arch)
        vf_sizes = net_arch.get("vf", []) if isinstance(net_arch, dict) else list(net_arch)
        self.actor_obs_dim = actor_obs_dim
        self.policy_net, self.latent_dim_pi = _mlp(actor_obs_dim, pi_sizes, activation_fn)
        self.value_net, self.latent_dim_vf = _mlp(feature_dim - critic_zero_inputs, vf_sizes, activation_fn)
        if critic_zero_inputs and vf_sizes:
            first: nn.Linear = self.value_net[0]  # type: ignore[assignment]
            zeros = th.zeros(first.out_features, critic_zero_inputs, dtype=first.weight.dtype)
            first.weight = nn.Parameter(th.cat([first.weight.data, zeros], dim=1))
            first.in_features = feature_dim
        elif critic_zero_inputs:  # no hidden layer: the value head reads every feature, drawn as SB3 draws it
            self.value_net, self.latent_dim_vf = _mlp(feature_dim, vf_sizes, activation_fn)

    def forward(self, features: th.Tensor) -> tuple[th.Tensor, th.Tensor]:
        return self.forward_actor(features), self.forward_critic(features)

    def forward_actor(self, features: th.Tensor) -> th.Tensor:
        return self.policy_net(features[..., : self.actor_obs_dim])

    def forward_critic(self, features: th.Tensor) -> th.Tensor:
        return self.value_net(features)

    def forward_critic_shared(self, local: th.Tensor, state: th.Tensor, index: th.Tensor) -> th.Tensor:
        """The critic's latent of ``[local[i] | state[index[i]]]`` for every row ``i``, its first layer's
        global part computed once per row of ``state``.

        :param local: ``(B, actor_obs_dim)`` each drone's local observation.
        :param state: ``(M, feature_dim - actor_obs_dim)`` each world-step's global state, once.
        :param index: ``(B,)`` int64, the row of ``state`` of each drone.

        :return: ``(B, latent_dim_vf)``, as ``forward_critic`` of the concatenated rows (to float rounding).
        """
        if len(self.value_net) == 0:  # no hidden layer: the value head reads the features themselves
            return th.cat([local, state.index_select(0, index)], dim=1)
        first: nn.Linear = self.value_net[0]  # type: ignore[assignment]
        split = self.actor_obs_dim
        per_world = F.linear(state, first.weight[:, split:], first.bias)  # (M, hidden): once a world-step
        # per_world[index] + local W_local^T, the gather as a row copy (index_select, several times faster
        # than advanced indexing here) that the matrix product then adds onto, as a bias.
        hidden = th.addmm(per_world.index_select(0, index), local, first.weight[:, :split].t())
        return self.value_net[1:](hidden)


class SharedActorCentralCriticPolicy(ActorCriticPolicy):
    """An ``ActorCriticPolicy`` whose actor reads the first ``actor_obs_dim`` observation values only.

    :param actor_obs_dim: length of the local observation at the front of each slot's observation.
    :param critic_zero_inputs: the last this many observation values start with zero weights in the critic
        (:class:`CentralisedMlpExtractor`); with ``ortho_init`` SB3 redraws every layer afterwards, so
        the initial networks then differ from a policy without them.
    :param *args, **kwargs: as for SB3's ``ActorCriticPolicy`` (``net_arch``, ``activation_fn``, ...).
    """

    def __init__(
        self,
        observation_space: spaces.Space,
        action_space: spaces.Space,
        lr_schedule: Any,
        *args: Any,
        actor_obs_dim: int,
        critic_zero_inputs: int = 0,
        **kwargs: Any,
    ) -> None:
        self.actor_obs_dim = actor_obs_dim
        self.critic_zero_inputs = critic_zero_inputs
        super().__init__(observation_space, action_space, lr_schedule, *args, **kwargs)

    # Whether the *_shared methods compute the critic's global-state layer once per world-step (True) or, the
    # slow path kept for tests, rebuild each drone's [local | global] row and run the plain networks.
    share_global_layer: bool = True

    def act(self, obs: th.Tensor) -> tuple[th.Tensor, th.Tensor]:
        """Sampled actions and their log-probabilities for ``obs``, from the actor alone (the rollout loop
        values the observations separately, while the environment steps). ``obs`` is ``(B, obs_dim)`` or
        the local slice alone, ``(B, actor_obs_dim)``."""
        features = self.extract_features(obs, self.pi_features_extractor)
        distribution = self._get_action_dist_from_latent(self.mlp_extractor.forward_actor(features))
        actions = distribution.get_actions()
        return actions, distribution.log_prob(actions)

    def predict_values_shared(self, local: th.Tensor, state: th.Tensor, index: th.Tensor) -> th.Tensor:
        """``(B, 1)`` values of the rows ``[local[i] | state[index[i]]]`` (shapes as in
        :meth:`CentralisedMlpExtractor.forward_critic_shared`)."""
        if not self._can_share:
            return self.predict_values(th.cat([local, state.index_select(0, index)], dim=1))
        return self.value_net(self.mlp_extractor.forward_critic_shared(local, state, index))

    def evaluate_actions_shared(
        self, local: th.Tensor, state: th.Tensor, index: th.Tensor, actions: th.Tensor
    ) -> tuple[th.Tensor, th.Tensor, th.Tensor | None]:
        """SB3's ``evaluate_actions`` (values ``(B, 1)``, log-probabilities ``(B,)``, entropies ``(B,)``)
        of the rows ``[local[i] | state[index[i]]]``, the critic's global-state layer once per row of
        ``state``."""
        if not self._can_share:
            return self.evaluate_actions(th.cat([local, state.index_select(0, index)], dim=1), actions)
        distribution = self._get_action_dist_from_latent(self.mlp_extractor.forward_actor(local))
        values = self.value_net(self.mlp_extractor.forward_critic_shared(local, state, index))
        return values, distribution.log_prob(actions), distribution.entropy()

    @property
    def _can_share(self) -> bool:
        # The split needs the observation itself as the features (SB3's FlattenExtractor on a flat Box).
        return self.share_global_layer and isinstance(self.features_extractor, FlattenExtractor)

    def _build_mlp_extractor(self) -> None:
        self.mlp_extractor = CentralisedMlpExtractor(
            self.features_dim,
            self.actor_obs_dim,
            self.net_arch,
            self.activation_fn,
            critic_zero_inputs=self.critic_zero_inputs,
        ).to(self.device)

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data["actor_obs_dim"] = self.actor_obs_dim
        if self.critic_zero_inputs:
            data["critic_zero_inputs"] = self.critic_zero_inputs
        return data
