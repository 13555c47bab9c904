"""Imitation warm start: the shared actor learns the rule-based CBF herder's commands before PPO.

PPO from random weights has to discover encirclement by itself: docs/facts.md section 7 and herdctl's own runs
found it settling on one side of the herd, fleeing it, or colliding for tens of millions of agent-steps.
The CBF herder of :mod:`herdctl.control.cbf` encircles the herd in nearly every episode. Behaviour cloning
fits the actor's mean action to the teacher's commands on the drones' own local observations (the teacher
acts on the world; the student sees only what it will see at execution), so PPO then starts from a policy
that already surrounds the herd and improves it on the reward. The student cannot copy the teacher exactly:
the teacher knows the drone count and keeps a convergence state, the student has four neighbours and the
herd in view.

``train.pretrain`` (:class:`PretrainConfig`) switches it on and sizes it; the paper's runs leave it off.
"""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

import numpy as np
import torch as th

from herdctl.control.base import Controller
from herdctl.env import HerdingEnvCore
from herdctl.env.config import HerdingEnvConfig, TaskConfig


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

    Returns:
        The mean loss of each epoch.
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
