"""Imitation warm start: the shared actor learns a rule-based herder's commands before PPO.

PPO from random weights has to discover encirclement by itself: docs/facts.md section 7 and herdctl's own runs
found it settling on one side of the herd, fleeing it, or colliding for tens of millions of agent-steps.
The CBF herder of :mod:`herdctl.control.cbf` encircles the herd in nearly every episode. Behaviour cloning
fits the actor's mean action to the teacher's commands on the drones' own local observations (the teacher
acts on the world; the student sees only what it will see at execution), so PPO then starts from a policy
that already surrounds the herd and improves it on the reward. The student cannot copy the teacher exactly:
the teacher knows the drone count and keeps a convergence state, the student has four neighbours and the
herd in view.

The drive task (``task=drive``) has the same problem, worse: fine-tunes of the encirclement policy never
learned to push the herd to the paddock (``results/drive_first/``), while Strombom's collect-and-drive rule
(:mod:`herdctl.control.strombom`) brings every herd in. ``teacher: strombom`` clones that rule instead; its
student sees the paddock (``obs.goal``) but only its nearest drones, where the rule ranks every drone round
the herd, so again it cannot copy the teacher exactly. PPO after this clone lost the drive in every run
that tried (``results/drive_imitation/``), so ``+experiment=drive`` sets ``only: true`` and ends with it.

``train.pretrain`` (:class:`PretrainConfig`) switches it on and sizes it; the paper's runs leave it off.
"""

from __future__ import annotations

import dataclasses
import logging
import time
from typing import NamedTuple

import numpy as np
import torch as th

from herdctl.control.base import Controller
from herdctl.control.learned import actor_of
from herdctl.env import HerdingEnvCore
from herdctl.env.config import HerdingEnvConfig, TaskConfig
from herdctl.tracking import McapLogWriter, formats
from herdctl.train.config import PRETRAIN_TEACHERS
from herdctl.train.plan import TrainingPlan
from herdctl.train.policy import SharedActorCentralCriticPolicy

log = logging.getLogger("herdctl.train")


class Demonstrations(NamedTuple):
    """What the teacher did: local observations ``(N, obs_size)`` and actions ``(N, 2)`` in the unit disc."""

    obs: np.ndarray
    actions: np.ndarray
    episodes: int


def collect_demonstrations(
    env: HerdingEnvConfig,
    task: TaskConfig,
    teacher: Controller,
    n_worlds: int,
    steps: int,
    every: int,
    seed: int,
    student: th.nn.Module | None = None,
) -> Demonstrations:
    """Fly ``n_worlds`` worlds for ``steps`` control steps and keep every ``every``-th step's observations
    with the teacher's actions.

    Without ``student`` the teacher flies (behaviour cloning's data). With one, the student flies (its
    action means) and the teacher only labels the states the student reaches: DAgger (Ross et al. 2011),
    which teaches the student to recover from its own mistakes, where cloning alone drifts.

    Episodes follow ``task`` (drone counts, terminations) and restart when they end, as in training. The
    actions are the teacher's velocity commands over the top speed (what the environment's action mapping
    turns back into the same commands).
    """
    core = HerdingEnvCore(dataclasses.replace(env, task=task), n_worlds, seed=seed)
    core.reset()
    teacher.reset(core.world)
    max_speed = env.world.env.drone.max_speed
    obs, actions = [], []
    episodes = 0
    for step in range(steps):
        command = teacher.act(core.world) / max_speed
        if step % every == 0:
            mask = core.active_mask
            obs.append(core.obs[mask].copy())
            actions.append(command[mask].astype(np.float32))
        if student is not None:
            with th.no_grad():
                flat = th.as_tensor(core.obs.reshape(-1, core.obs_size))
                command = np.clip(student(flat).numpy(), -1.0, 1.0).reshape(command.shape)
        result = core.step(command)
        done = np.flatnonzero(result.terminated | result.truncated)
        if done.size:
            episodes += int(done.size)
            core.reset(worlds=done)
            teacher.reset(core.world, done)
    core.close()
    return Demonstrations(np.concatenate(obs), np.concatenate(actions), episodes)


def merge(a: Demonstrations, b: Demonstrations) -> Demonstrations:
    """DAgger's aggregate: both data sets."""
    return Demonstrations(
        np.concatenate((a.obs, b.obs)), np.concatenate((a.actions, b.actions)), a.episodes + b.episodes
    )


def clone_actor(
    actor: th.nn.Module,
    demos: Demonstrations,
    epochs: int,
    batch_size: int,
    learning_rate: float,
    seed: int,
) -> list[float]:
    """Fit ``actor`` (local observation -> action mean) to the demonstrations by mean squared error.

    :return: The mean loss of each epoch.
    """
    x = th.as_tensor(demos.obs)
    y = th.as_tensor(demos.actions)
    optimiser = th.optim.Adam(actor.parameters(), lr=learning_rate)
    generator = th.Generator().manual_seed(seed)
    losses = []
    for _ in range(epochs):
        order = th.randperm(len(x), generator=generator)
        total = 0.0
        for start in range(0, len(x), batch_size):
            rows = order[start : start + batch_size]
            loss = th.nn.functional.mse_loss(actor(x[rows]), y[rows])
            optimiser.zero_grad()
            loss.backward()
            optimiser.step()
            total += float(loss.detach()) * len(rows)
        losses.append(total / len(x))
    return losses


class LocalActor(th.nn.Module):
    """The policy's actor (:func:`herdctl.control.learned.actor_of`, the policy's own modules) as a module
    from a training slot's observation ``(..., slot_size)``, of which it reads the local part ``[...,
    :actor_obs_dim]``, to the action mean ``(..., 2)``: what imitation fits."""

    def __init__(self, policy: SharedActorCentralCriticPolicy, actor_obs_dim: int) -> None:
        super().__init__()
        self.actor = actor_of(policy)
        self.actor_obs_dim = actor_obs_dim

    def forward(self, obs: th.Tensor) -> th.Tensor:
        return self.actor(obs[..., : self.actor_obs_dim])


def teacher_of(name: str | None) -> Controller:
    """The rule-based herder that ``train.pretrain.teacher`` names, with its preset's parameters
    (``conf/controller/<name>.yaml``): ``cbf`` or ``strombom`` (which drives with a paddock, else rings)."""
    from herdctl.control import CBFController, StrombomController

    if name == "cbf":
        return CBFController()
    if name == "strombom":
        return StrombomController()
    allowed = ", ".join(PRETRAIN_TEACHERS)
    raise ValueError(f"train.pretrain.teacher={name!r} has no teacher: allowed {allowed}")


def warm_start(
    plan: TrainingPlan,
    policy: SharedActorCentralCriticPolicy,
    actor_obs_dim: int,
    mcap: McapLogWriter | None = None,
) -> list[float]:
    """Behaviour-clone ``policy``'s actor on the teacher (``train.pretrain``: DAgger rounds of
    :func:`collect_demonstrations` and :func:`clone_actor`), then set its log std. Logs the fit, also to
    ``/train/pretrain`` of ``mcap``. Returns the per-epoch losses.

    :param plan: the run's plan (its ``train.pretrain``, environment and seed).
    :param policy: the policy whose actor learns.
    :param actor_obs_dim: the size of the local part of a slot's observation.
    :param mcap: the run's MCAP log.
    """
    cfg = plan.train.pretrain
    started = time.perf_counter()
    task = plan.env.task  # the run's own drone range and terminations, not the first level's
    steps = max(1, int(round(cfg.seconds * plan.env.world.env.control_hz)))
    actor = LocalActor(policy, actor_obs_dim)
    losses: list[float] = []
    demos = None
    for round_ in range(cfg.dagger_rounds + 1):
        fresh = collect_demonstrations(
            plan.env,
            task,
            teacher_of(cfg.teacher),
            cfg.worlds,
            steps,
            cfg.every,
            seed=plan.seed + 7919 * (round_ + 1),
            student=actor if round_ else None,
        )
        demos = fresh if demos is None else merge(demos, fresh)
        losses += clone_actor(actor, demos, cfg.epochs, cfg.batch_size, cfg.learning_rate, plan.seed + round_)
        # A round takes minutes on long drive episodes: say where it stands.
        log.info(
            "imitation round %d of %d (%s): %d drone-steps, mse %.4f, %.0f s",
            round_ + 1,
            cfg.dagger_rounds + 1,
            "the teacher flies" if round_ == 0 else "the student flies, the teacher labels",
            len(demos.obs),
            losses[-1],
            time.perf_counter() - started,
        )
    assert demos is not None
    with th.no_grad():
        policy.log_std.fill_(cfg.log_std)
    wall = time.perf_counter() - started
    log.info(
        "imitation warm start: %s, %d drone-steps from %d episodes, mse %.4f -> %.4f in %.0f s",
        cfg.teacher,
        len(demos.obs),
        demos.episodes,
        losses[0],
        losses[-1],
        wall,
    )
    if mcap is not None:
        mcap.write_metrics(
            formats.TRAIN_PRETRAIN,
            {
                "teacher": cfg.teacher,
                "samples": len(demos.obs),
                "episodes": demos.episodes,
                "loss_first": losses[0],
                "loss_last": losses[-1],
                "losses": losses,
                "wall_s": wall,
            },
            mcap.elapsed_s(),
        )
    return losses
