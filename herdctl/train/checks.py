"""What a training run checks before anything is made: the config (:func:`herdctl.train.plan.plan_training`),
the memory it needs, and a checkpoint it starts or continues from (readable, of the config's observation
layout and network shapes)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from gymnasium import spaces
from omegaconf import DictConfig

from herdctl.env.layout import observation_layout
from herdctl.env.memory import slot_size
from herdctl.errors import ConfigError
from herdctl.memory import require_memory
from herdctl.tracking.checkpoint import CheckpointError, check_layout, load_zip, read_state
from herdctl.train.plan import (
    SIZE_KEYS,
    TrainingPlan,
    critic_added,
    plan_training,
    policy_kwargs,
    training_memory,
)
from herdctl.train.policy import SharedActorCentralCriticPolicy
from herdctl.train.widen import Widening, widening


def checkpoint_widening(state: dict[str, Any], plan: TrainingPlan) -> Widening | None:
    """The :class:`~herdctl.train.widen.Widening` that starts ``plan`` from a checkpoint of state ``state``
    trained without inputs this config adds (``obs.goal``), or None where the checkpoint's observation
    layout is not that narrower one (the same as this config's included: nothing to widen)."""
    spread = widening(plan.env)
    if spread is None:
        return None
    saved = [(s["name"], s["offset"], s["length"]) for s in state.get("observation_layout", [])]
    return spread if saved == [(s.name, s.offset, s.length) for s in spread.narrow_actor] else None


def check_checkpoint(path: str | Path, plan: TrainingPlan, widen: bool = False) -> dict[str, Any]:
    """The state of checkpoint ``path`` if it can start or continue a run of ``plan``: readable, of the same
    observation layout, and with networks of the config's shapes. :class:`CheckpointError` names the
    first difference. Nothing is built but the policy's networks.

    :param widen: a new run (``init_from``): a checkpoint trained without inputs this config adds also fits
        (:mod:`herdctl.train.widen`), checked with its networks widened.
    """
    path = Path(path)
    state = read_state(path)
    actor = observation_layout(plan.env.obs, plan.env.world)
    spread = checkpoint_widening(state, plan) if widen else None
    if spread is None:
        check_layout(path, state, actor, "use a config with its env and obs groups")
    data, params = load_zip(path)
    slot = slot_size(plan.env)
    expected = slot if spread is None else spread.narrow_slot.size  # the checkpoint's own, before widening
    shape = getattr(data.get("observation_space") if data else None, "shape", None)
    if shape != (expected,):
        clocks = _critic_clocks_clash(state, plan)
        raise CheckpointError(
            f"checkpoint {path} expects observations of shape {shape}, this config makes ({expected},): "
            + (clocks or "the global state's layout differs (env or obs group)")
        )
    policy = SharedActorCentralCriticPolicy(
        spaces.Box(-1.0, 1.0, (slot,), dtype=np.float32),
        spaces.Box(-1.0, 1.0, (2,), dtype=np.float32),
        lambda _: plan.algo.learning_rate,
        **policy_kwargs(plan.algo, actor.size, critic_added(plan.env)),
    )
    try:
        policy.load_state_dict(params["policy"] if spread is None else spread.widen(params["policy"]))
    except (KeyError, RuntimeError) as exc:
        detail = str(exc).strip().splitlines()
        first = detail[1].strip() if len(detail) > 1 else detail[0] if detail else type(exc).__name__
        raise CheckpointError(
            f"checkpoint {path}'s networks do not fit this config's "
            f"algo.actor_net={list(plan.algo.actor_net)}, algo.critic_net={list(plan.algo.critic_net)}, "
            f"algo.activation={plan.algo.activation}: {first}"
        ) from exc
    return state


def _critic_clocks_clash(state: dict[str, Any], plan: TrainingPlan) -> str | None:
    """What to tell a user whose checkpoint and config differ in ``obs.critic_clocks`` (the critic's global
    state holds the success hold's progress or not), or None where they agree. A checkpoint made before the
    key existed was trained without it."""
    saved = state.get("config", {})
    saved_obs = saved.get("obs", {}) if isinstance(saved, dict) else {}
    trained = bool(saved_obs.get("critic_clocks", False)) if isinstance(saved_obs, dict) else False
    if trained == plan.env.obs.critic_clocks:
        return None
    word = "true" if trained else "false"
    return (
        f"it was trained with obs.critic_clocks={word}, this config has "
        f"obs.critic_clocks={'true' if plan.env.obs.critic_clocks else 'false'}: add obs.critic_clocks={word}"
    )


def validate_training(cfg: DictConfig | dict[str, Any]) -> TrainingPlan:
    """Everything a new run checks before its folder is made: the config (:func:`plan_training`), an
    ``init_from`` checkpoint (:func:`check_checkpoint`) and the memory it needs."""
    plan = plan_training(cfg)
    if not plan.env.obs.active_flag:
        raise ConfigError("obs.active_flag=false: training needs the active flag to mask padded slots")
    require_memory(training_memory(plan), "this training run", plan.config, SIZE_KEYS)
    init_from = plan.config.get("init_from")
    if init_from and plan.train.pretrain.only:
        # A run from init_from weights skips the warm start, so `only` would end it on the start weights.
        raise ConfigError(
            f"train.pretrain.only=true with init_from={init_from}: a run from another's weights has no warm "
            "start, so it would end untrained; drop init_from, or set train.pretrain.only=false"
        )
    if init_from:
        check_checkpoint(init_from, plan, widen=True)
    return plan
