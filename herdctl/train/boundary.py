"""The training state at a rollout boundary: what decides a run's future, copied (:class:`Boundary`), put
back into the model, written into a checkpoint's JSON state and arrays, and read back from one.

A checkpoint holds every state that decides the run's future (the weights, Adam's moments, the NumPy, torch
and Python random streams, the return normaliser's statistics and running returns, the curriculum level and
its promotion tally, the counters, and every world's episode in progress with the model's last
observations), so that a run resumed from it goes on as the run left alone (:class:`herdctl.train.trainer.
Trainer`). The files themselves are :mod:`herdctl.tracking.checkpoint`'s.
"""

from __future__ import annotations

import copy
import random
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch as th
from stable_baselines3 import PPO

from herdctl.env import HerdingVecEnv
from herdctl.tracking.checkpoint import CheckpointError, layout_record
from herdctl.train.normalize import ReturnNormalizer
from herdctl.train.plan import TrainingPlan
from herdctl.world.drones import StateNotRestorable

# State of a PPO model that decides its future, beyond the policy's and optimizer's state dicts.
MODEL_ATTRS = (
    "num_timesteps",
    "_n_updates",
    "_last_obs",
    "_last_episode_starts",
    "_current_progress_remaining",
    "_episode_num",
)


@dataclass
class Boundary:
    """The training state at a rollout boundary (between a PPO update and the next rollout, or where a level
    ended), copied: what a checkpoint of that moment holds, and what ``interrupted.zip`` holds after a
    Ctrl-C or SIGTERM mid-rollout."""

    policy: dict[str, th.Tensor]
    optimizer: dict[str, Any]
    model: dict[str, Any]
    rng: dict[str, Any]
    env: dict[str, np.ndarray] | None
    normalizer: dict[str, np.ndarray] | None
    state: dict[str, Any]
    counters: dict[str, Any]


def capture(
    model: PPO,
    vec: HerdingVecEnv | ReturnNormalizer,
    herding: HerdingVecEnv,
    state: dict[str, Any],
    counters: dict[str, Any],
) -> Boundary:
    """The state now (call it at a rollout boundary), copied.

    :param model: the PPO model being trained.
    :param vec: the environment the model steps (``herding``, or the return normaliser around it).
    :param herding: the batched environment (its worlds' episodes in progress).
    :param state: the trainer's run state (level, agent-steps, promotion tally, ...).
    :param counters: the trainer's checkpointed counters.
    """
    attrs = {}
    for name in MODEL_ATTRS:
        value = getattr(model, name, None)
        attrs[name] = value.copy() if isinstance(value, np.ndarray) else value
    normalizer = None
    if isinstance(vec, ReturnNormalizer):
        rms = vec.ret_rms
        normalizer = {
            "mean": np.array(rms.mean, dtype=np.float64),
            "var": np.array(rms.var, dtype=np.float64),
            "count": np.array(rms.count, dtype=np.float64),
            "returns": np.array(vec.returns, dtype=np.float64),
        }
    try:
        env = herding.get_state()
    except StateNotRestorable:
        env = None
    return Boundary(
        policy={k: v.detach().clone() for k, v in model.policy.state_dict().items()},
        optimizer=clone_optimizer_state(model.policy.optimizer.state_dict()),
        model=attrs,
        rng={
            "torch": th.get_rng_state(),
            "numpy": np.random.get_state(),  # noqa: NPY002 - the global stream SB3's buffer draws from
            "python": random.getstate(),
        },
        env=env,
        normalizer=normalizer,
        state=copy.deepcopy(state),
        counters=dict(counters),
    )


def rewind(model: PPO, boundary: Boundary) -> None:
    """Put the model back at ``boundary`` (to write it after an interrupt cut a rollout short)."""
    model.policy.load_state_dict(boundary.policy)
    model.policy.optimizer.load_state_dict(boundary.optimizer)
    for name, value in boundary.model.items():
        setattr(model, name, value)


def checkpoint_contents(
    boundary: Boundary, plan: TrainingPlan, herding: HerdingVecEnv, extra: dict[str, Any] | None = None
) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """What a checkpoint of ``boundary`` holds beside the model: its JSON state and its arrays (random
    streams, the return normaliser's statistics, the worlds' episodes in progress). ``extra``: more JSON
    state."""
    st = boundary.state
    levels = plan.curriculum.levels
    nxt = int(st["next_level"])
    kind, _, pos, has_gauss, gauss = boundary.rng["numpy"]
    version, internal, gauss_next = boundary.rng["python"]
    state = {
        "config": plan.config,
        "level": st["level"],
        "level_name": levels[st["level"]].name,
        "next_level": nxt,
        "next_level_name": levels[nxt].name if nxt < len(levels) else None,
        "agent_steps": st["agent_steps"],
        "tracker": st["tracker"],
        "pretrained": st["pretrained"],
        "actor_frozen_updates": st["actor_frozen_updates"],
        "actor_held": st["actor_held"],
        "counters": boundary.counters,
        "episodes_started": (
            boundary.env["episodes_started"].tolist()
            if boundary.env is not None
            else herding.episodes_started.tolist()
        ),
        "episodes_in_progress": boundary.env is not None,
        "observation_layout": layout_record(herding.layout),
        "actor_obs_dim": herding.actor_obs_dim,
        "return_rms": (
            {k: float(boundary.normalizer[k]) for k in ("mean", "var", "count")}
            if boundary.normalizer is not None
            else None
        ),
        **(extra or {}),
        "rng": {
            "numpy": [kind, int(pos), int(has_gauss), float(gauss)],
            "python": [version, list(internal), gauss_next],
        },
    }
    arrays: dict[str, np.ndarray] = {
        "rng/torch": boundary.rng["torch"].numpy(),
        "rng/numpy": np.asarray(boundary.rng["numpy"][1]),
    }
    if boundary.normalizer is not None:
        arrays.update({f"normalizer/{k}": v for k, v in boundary.normalizer.items()})
    if boundary.env is not None:
        arrays.update({f"env/{k}": v for k, v in boundary.env.items()})
    return state, arrays


def restore_model(model: PPO, data: dict[str, Any], params: dict[str, Any]) -> None:
    """The policy, Adam's state and the model attributes (:data:`MODEL_ATTRS`) of a checkpoint's zip
    (``data``, ``params``: :func:`herdctl.tracking.checkpoint.load_zip`)."""
    model.set_parameters(params, exact_match=True, device="cpu")  # the policy and Adam's state
    for name in MODEL_ATTRS:
        if name in data:
            setattr(model, name, data[name])


def restore_episodes(
    path: Path, herding: HerdingVecEnv, model: PPO, saved: dict[str, Any], arrays: dict[str, np.ndarray]
) -> None:
    """The worlds' episodes in progress of checkpoint ``path`` (its JSON state ``saved`` and ``arrays``);
    a checkpoint without them (format 1, pybullet, or taken before the first reset) starts new episodes
    from its scenario counters."""
    env = {k.split("/", 1)[1]: v for k, v in arrays.items() if k.startswith("env/")}
    if env:
        try:
            herding.set_state(env)
        except ValueError as exc:
            raise CheckpointError(f"checkpoint {path}: its episodes in progress do not fit: {exc}") from exc
    else:  # format 1, pybullet, or taken before the first reset: new episodes from the saved counters
        herding.set_episodes_started(saved.get("episodes_started", 0))
        model._last_obs = None


def set_return_rms(normalizer: ReturnNormalizer, record: dict[str, Any]) -> None:
    """The return normaliser's statistics from a checkpoint's JSON ``return_rms`` record."""
    rms = normalizer.ret_rms
    rms.mean = np.asarray(record["mean"], dtype=np.float64)
    rms.var = np.asarray(record["var"], dtype=np.float64)
    rms.count = float(record["count"])


def restore_normalizer(
    normalizer: ReturnNormalizer, saved: dict[str, Any], arrays: dict[str, np.ndarray]
) -> None:
    """The return normaliser's statistics and running returns from a checkpoint's arrays, else (an older
    checkpoint) its statistics from the JSON state."""
    rms = normalizer.ret_rms
    if "normalizer/mean" in arrays:
        rms.mean = arrays["normalizer/mean"].copy()
        rms.var = arrays["normalizer/var"].copy()
        rms.count = float(arrays["normalizer/count"])
        normalizer.returns = arrays["normalizer/returns"].copy()
    elif saved.get("return_rms"):
        set_return_rms(normalizer, saved["return_rms"])


def restore_rng(saved: dict[str, Any], arrays: dict[str, np.ndarray]) -> None:
    """The torch, NumPy and Python random streams of a checkpoint (call it last: nothing may draw from the
    streams after them); a checkpoint without them leaves the streams as they are."""
    if "rng/torch" in arrays:
        th.set_rng_state(th.from_numpy(arrays["rng/torch"].copy()))
        kind, pos, has_gauss, gauss = saved["rng"]["numpy"]
        np.random.set_state(  # noqa: NPY002 - SB3's minibatches draw from the global stream
            (kind, arrays["rng/numpy"].copy(), pos, has_gauss, gauss)
        )
        version, internal, gauss_next = saved["rng"]["python"]
        random.setstate((version, tuple(internal), gauss_next))


def clone_optimizer_state(state: dict[str, Any]) -> dict[str, Any]:
    """A copy of an optimizer's ``state_dict()`` whose tensors (Adam's moments) are cloned (``deepcopy``
    takes 50 ms for the default networks' Adam state, this a fraction of a millisecond)."""
    return {
        "state": {
            key: {name: v.clone() if isinstance(v, th.Tensor) else v for name, v in moments.items()}
            for key, moments in state["state"].items()
        },
        "param_groups": [{**group, "params": list(group["params"])} for group in state["param_groups"]],
    }
