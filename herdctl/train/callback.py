"""The SB3 callback that runs the curriculum inside ``PPO.learn``: agent-steps, episode outcomes, promotion,
checkpoint and evaluation due dates, sampled trajectories and the per-update metrics."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, Protocol

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback

from herdctl.env.terminations import ENDINGS, FAILURES
from herdctl.tracking import McapLogWriter, formats
from herdctl.train.curriculum import PromotionTracker, episode_success
from herdctl.train.display import TrainingDisplay, cycle_rate

if TYPE_CHECKING:
    from herdctl.env.vec_env import HerdingVecEnv
    from herdctl.tracking.sb3 import SB3Outputs
    from herdctl.train.display import Snapshot
    from herdctl.train.periodic_eval import PeriodicEvaluator
    from herdctl.train.plan import TrainingPlan


class Trainer(Protocol):
    """What the callback needs of the trainer that owns it (:class:`herdctl.train.trainer.Trainer`), so that
    this module does not import the one that imports it."""

    plan: TrainingPlan
    herding: HerdingVecEnv
    state: dict[str, Any]  # checkpointed run state: agent_steps, tracker, ...
    counters: dict[str, Any]  # checkpointed counters: next_checkpoint, episode_count, updates, ...
    evaluator: PeriodicEvaluator | None
    outputs: SB3Outputs | None
    actor_frozen_updates: int
    actor_held: bool

    def at_rollout_boundary(self) -> None: ...

    def snapshot(self, level_steps: int) -> Snapshot: ...

    def _hold_actor(self, hold: bool) -> None: ...


class CurriculumCallback(BaseCallback):
    """Per step: count agent-steps, judge finished episodes, note when a periodic checkpoint is due; per
    rollout: let the trainer keep the boundary and checkpoint; per update: log; stop a level when its
    promotion rule says so. Its counters live in the trainer's ``counters`` (checkpointed)."""

    def __init__(self, trainer: Trainer, mcap: McapLogWriter, ui: TrainingDisplay) -> None:
        super().__init__()
        self.trainer = trainer
        self.mcap = mcap
        self.ui = ui
        self.tracker: PromotionTracker | None = None
        self.level = 0
        self.trajectory: list[tuple[float, np.ndarray, np.ndarray, np.ndarray]] | None = None
        # Each slot's reward summed since its world's episode began (an episode under way when the run
        # resumed counts from the resume).
        self.returns = np.zeros(0)
        # Rollout boundaries (where the run stood as a rollout began): the last one of the window logged
        # before, and the latest; a window's rate is measured between them, over whole PPO cycles.
        self.window_boundary: Snapshot | None = None
        self.boundary: Snapshot | None = None
        self._reset_window()

    @property
    def episode_count(self) -> int:
        return int(self.trainer.counters["episode_count"])

    @episode_count.setter
    def episode_count(self, value: int) -> None:
        self.trainer.counters["episode_count"] = int(value)

    @property
    def updates(self) -> int:
        return int(self.trainer.counters["updates"])

    @updates.setter
    def updates(self, value: int) -> None:
        self.trainer.counters["updates"] = int(value)

    def start_level(self, level: int, tracker: PromotionTracker) -> None:
        self.level = level
        self.tracker = tracker

    def _reset_window(self) -> None:
        self.window_boundary = self.boundary
        self.window_steps = 0
        self.term_sums: dict[str, float] = {}
        self.episodes = 0
        self.successes = 0
        self.endings: dict[str, int] = {}
        self.final_effectiveness: list[float] = []
        self.episode_returns: list[float] = []
        self.episode_seconds: list[float] = []

    def _on_rollout_start(self) -> None:
        assert self.tracker is not None
        self.trainer.state["tracker"] = self.tracker.state()
        self.trainer.at_rollout_boundary()
        # After any evaluation or checkpoint made there: their seconds belong to the cycle before.
        self.boundary = self.trainer.snapshot(self.tracker.timesteps)
        self.ui.at_rollout_boundary(self.boundary)

    def _on_step(self) -> bool:
        trainer = self.trainer
        herding = trainer.herding
        # The transition's mask is the one of the observations the actions answered.
        mask = self.locals["obs_tensor"][:, trainer.herding.active_flag_index].numpy() > 0.5
        active = int(mask.sum())
        trainer.state["agent_steps"] += active
        self.window_steps += active
        assert self.tracker is not None
        self.tracker.add_steps(active)
        for name, term in herding.reward_terms.items():
            self.term_sums[name] = self.term_sums.get(name, 0.0) + float(term[mask].sum())
        self._add_returns(mask)
        self._sample_trajectory()
        terminal = herding.last_terminal
        if terminal is not None and terminal.worlds.size:
            level = trainer.plan.curriculum.levels[self.level]
            d_star = herding.reward_model.desired_spacing(
                terminal.drone_xy, terminal.cattle_xy, terminal.drone_mask
            )
            ok = episode_success(
                level.success,
                terminal.failed,
                terminal.drone_xy,
                terminal.cattle_xy,
                terminal.drone_mask,
                d_star,
                succeeded=np.array([reason == "success" for reason in terminal.reasons], dtype=bool),
            )
            self.tracker.record(ok)
            self.episodes += int(terminal.worlds.size)
            self.successes += int(ok.sum())
            for reason in terminal.reasons:
                self.endings[reason] = self.endings.get(reason, 0) + 1
            self.final_effectiveness.extend(terminal.effectiveness.tolist())
            self.episode_seconds.extend(terminal.seconds.tolist())
        every = trainer.plan.train.checkpoint_every
        counters = trainer.counters
        if every and trainer.state["agent_steps"] >= counters["next_checkpoint"]:
            counters["checkpoint_due"] = True  # written at the next rollout boundary
            while counters["next_checkpoint"] <= trainer.state["agent_steps"]:
                counters["next_checkpoint"] += every
        if trainer.evaluator is not None and trainer.state["agent_steps"] >= counters["next_eval"]:
            counters["eval_due"] = True  # evaluated at the next rollout boundary
            eval_every = trainer.plan.train.eval.every
            while counters["next_eval"] <= trainer.state["agent_steps"]:
                counters["next_eval"] += eval_every
        return not self.tracker.done

    def _add_returns(self, mask: np.ndarray) -> None:
        """Sum each flying drone's reward over its episode; at a world's episode end, keep the mean over
        its drones (the episode return per drone) and start its sums again.

        :param mask: ``(W*D,)`` the slots that flew this transition.
        """
        herding = self.trainer.herding
        reward = np.asarray(herding.last_reward, dtype=float)
        if self.returns.shape != reward.shape:
            self.returns = np.zeros(reward.shape)
        self.returns += np.where(mask, reward, 0.0)
        terminal = herding.last_terminal
        if terminal is None or not terminal.worlds.size:
            return
        slots = self.returns.shape[0] // herding.n_worlds
        sums = self.returns.reshape(herding.n_worlds, slots)
        flew = mask.reshape(herding.n_worlds, slots)[terminal.worlds]
        per_drone = sums[terminal.worlds].sum(1) / np.maximum(flew.sum(1), 1)
        self.episode_returns.extend(per_drone.tolist())
        sums[terminal.worlds] = 0.0

    def _sample_trajectory(self) -> None:
        """World 0's every n-th episode goes to the MCAP log at ``trajectory_hz``."""
        cfg = self.trainer.plan.train
        if not cfg.trajectory_every:
            return
        herding = self.trainer.herding
        env = self.trainer.plan.env.world.env
        terminal = herding.last_terminal
        ended = terminal is not None and bool((terminal.worlds == 0).any())
        if self.trajectory is not None:
            self.trajectory_step += 1
            t = self.trajectory_step * env.dt
            if ended:  # world 0 has been reset already: its last frame is in the snapshot
                i = int(np.flatnonzero(terminal.worlds == 0)[0])
                self.trajectory.append(
                    (t, terminal.drone_xy[i], terminal.cattle_xy[i], terminal.drone_mask[i])
                )
                self._write_trajectory()
            elif self.trajectory_step % max(1, round(env.control_hz / cfg.trajectory_hz)) == 0:
                self.trajectory.append((t, *herding.frame(0)))
        if ended:
            self.episode_count += 1
            if self.episode_count % cfg.trajectory_every == 0:
                self.trajectory = [(0.0, *herding.frame(0))]
                self.trajectory_step = 0
                self.trajectory_start = self.mcap.elapsed_s()

    def _write_trajectory(self) -> None:
        assert self.trajectory is not None
        topic = formats.train_scene_topic(self.episode_count)
        meta = {"episode": self.episode_count, "level": self.level}
        for t, drones, cows, mask in self.trajectory:
            self.mcap.write_scene(
                topic, self.trajectory_start + t, drones, cows, drone_mask=mask, metadata=meta
            )
        self.trajectory = None

    def _on_rollout_end(self) -> None:
        trainer = self.trainer
        if trainer.actor_frozen_updates > 0:  # the update about to run is one with the actor held
            trainer.actor_frozen_updates -= 1
        elif trainer.actor_held:
            trainer._hold_actor(False)
        self.updates += 1
        if self.updates % self.trainer.plan.train.log_every:
            return
        n = max(self.window_steps, 1)
        sb3 = self.model.logger.name_to_value  # the previous update's losses, not yet dumped
        tracker = self.tracker
        assert tracker is not None
        metrics: dict[str, Any] = {
            "level": self.level + 1,
            "level_name": self.trainer.plan.curriculum.levels[self.level].name,
            "agent_steps": self.trainer.state["agent_steps"],
            # agent-steps per training second (evaluations excluded) over the window's whole PPO cycles:
            # rollout boundaries to rollout boundary, each rollout with its update; null in an attempt's
            # first window, which holds a rollout but no update yet (herdctl.train.display)
            "agent_steps_per_s": self._window_rate(),
            "success_rate": tracker.success_rate,
            "level_episodes": tracker.episodes,
            "episodes": self.episodes,
            "effectiveness": float(np.mean(self.final_effectiveness)) if self.final_effectiveness else None,
            # the mean over the window's ended episodes of their return per drone (undiscounted, the
            # environment's reward before return normalisation); null in updates where no episode ended
            "episode_return": float(np.mean(self.episode_returns)) if self.episode_returns else None,
            # the mean length of the window's ended episodes, s (SB3's ep_len_mean, in seconds): an objective
            # that pays for ending early shows as episodes that shorten as the policy learns; null as above
            "episode_seconds": float(np.mean(self.episode_seconds)) if self.episode_seconds else None,
            "collisions": self.endings.get("collision", 0),
            "failures": sum(self.endings.get(name, 0) for name in FAILURES),
        }
        if metrics["agent_steps_per_s"] is not None:  # checkpointed: a resumed run's rate till it has its own
            self.trainer.counters["agent_steps_per_s"] = metrics["agent_steps_per_s"]
        for name in ENDINGS:  # how the window's episodes ended, by reason
            metrics[f"endings/{name}"] = self.endings.get(name, 0)
        for name, total in self.term_sums.items():
            metrics[f"reward/{name}"] = total / n
        for key in (
            "policy_gradient_loss",
            "value_loss",
            "entropy_loss",
            "approx_kl",
            "clip_fraction",
            "explained_variance",
        ):
            if f"train/{key}" in sb3:
                metrics[f"loss/{key}"] = float(sb3[f"train/{key}"])
        now = trainer.snapshot(tracker.timesteps)
        metrics.update(level_agent_steps=tracker.timesteps, wall_s=now.wall_s)
        eta = self.ui.update(now, metrics)
        metrics["eta_s"] = eta.seconds  # an upper bound (herdctl.train.display)
        metrics["eta_agent_steps_per_s"] = eta.rate  # the rate it assumes
        self.mcap.write_metrics(formats.TRAIN_METRICS, metrics, self.mcap.elapsed_s())
        if trainer.outputs is not None:
            trainer.outputs.write("train", metrics, now.agent_steps)
        self._reset_window()

    def _window_rate(self) -> float | None:
        """Agent-steps per training second between the window's first rollout boundary and its latest.

        :return: the rate in agent-steps/s, or None when the window holds no whole cycle.
        """
        if self.window_boundary is None or self.boundary is None:
            return None
        return cycle_rate(self.window_boundary, self.boundary)
