"""The PPO model a training run trains: :class:`herdctl.train.ppo.HerdingPPO` with the shared actor and
centralised critic (:class:`herdctl.train.policy.SharedActorCentralCriticPolicy`) and the masked rollout
buffer (:class:`herdctl.train.buffer.WorldStepRolloutBuffer`), built from ``algo``'s hyperparameters."""

from __future__ import annotations

import warnings

from stable_baselines3 import PPO
from stable_baselines3.common.vec_env import VecEnv

from herdctl.env import HerdingVecEnv
from herdctl.train.buffer import WorldStepRolloutBuffer
from herdctl.train.plan import TrainingPlan, critic_added, policy_kwargs
from herdctl.train.policy import SharedActorCentralCriticPolicy
from herdctl.train.ppo import HerdingPPO


def build_model(plan: TrainingPlan, vec: VecEnv, herding: HerdingVecEnv) -> PPO:
    """A new model of ``plan``'s ``algo`` on ``vec`` (``herding``, or the return normaliser around it).

    :param plan: the validated configuration.
    :param vec: the environment the model steps.
    :param herding: the batched environment: its slots, the observation's active flag and the actor's part.
    """
    a = plan.algo
    rows = a.n_steps * vec.num_envs
    with warnings.catch_warnings():
        # SB3 asks for batch_size to divide n_steps x n_envs; the masked buffer minibatches the active
        # rows only, whose count varies, so that advice does not apply here.
        warnings.filterwarnings("ignore", message="You have specified a mini-batch size")
        model = HerdingPPO(
            SharedActorCentralCriticPolicy,
            vec,
            learning_rate=a.learning_rate,
            n_steps=a.n_steps,
            batch_size=min(a.batch_size, rows),
            n_epochs=a.n_epochs,
            gamma=a.gamma,
            gae_lambda=a.gae_lambda,
            clip_range=a.clip_range,
            ent_coef=a.ent_coef,
            vf_coef=a.vf_coef,
            max_grad_norm=a.max_grad_norm,
            target_kl=a.target_kl,
            seed=plan.seed,
            device="cpu",
            rollout_buffer_class=WorldStepRolloutBuffer,
            rollout_buffer_kwargs={
                "active_flag_index": herding.active_flag_index,
                "local_dim": herding.actor_obs_dim,
                "slots_per_world": herding.n_slots,
            },
            policy_kwargs=policy_kwargs(a, herding.actor_obs_dim, critic_added(plan.env)),
            verbose=0,
        )
        model.rollout_threads = a.rollout_threads
        model.minibatch = a.minibatch
        model.active_flag_index = herding.active_flag_index
        return model
