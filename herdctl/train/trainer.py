"""``herdctl train``: PPO over the curriculum, with checkpoints, MCAP logs and a tracked run folder.

Read top to bottom it is the algorithm: build the environment and the model, then for every curriculum
level set the task, learn until the level is mastered or its budget spent, and checkpoint; log every update;
evaluate on fixed dev-split scenarios every ``train.eval.every`` agent-steps
(:mod:`herdctl.train.periodic_eval`; the run's bookkeeping of it, due dates and the best,
:mod:`herdctl.train.eval_bookkeeping`).
Checkpoints are taken at rollout boundaries and hold everything that decides the run's future
(:mod:`herdctl.train.boundary`), so that a resumed run continues exactly as it would have gone on
(:class:`Trainer`). A new or resumed run is started by :mod:`herdctl.train.launch`, after everything that
can fail is checked (:mod:`herdctl.train.checks`). The plan (the validated config, each level's task, the
estimated memory) is :mod:`herdctl.train.plan`; the model :mod:`herdctl.train.model`; what runs inside
``PPO.learn`` (agent-steps, promotion, logging) is :mod:`herdctl.train.callback`.
"""

from __future__ import annotations

import contextlib
import dataclasses
import logging
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch as th
from stable_baselines3 import PPO
from stable_baselines3.common.logger import Logger

from herdctl.env import HerdingVecEnv
from herdctl.errors import ConfigError
from herdctl.tracking import McapLogWriter, RunFolder, formats
from herdctl.tracking.checkpoint import (
    load_zip,
    next_level,
    read_arrays,
    read_state,
    save_checkpoint,
)
from herdctl.tracking.sb3 import McapKVWriter, SB3Outputs
from herdctl.tracking.signals import deferred_stops, stop_signals
from herdctl.train.boundary import (
    Boundary,
    capture,
    checkpoint_contents,
    restore_episodes,
    restore_model,
    restore_normalizer,
    restore_rng,
    rewind,
    set_return_rms,
)
from herdctl.train.callback import CurriculumCallback
from herdctl.train.checks import check_checkpoint, checkpoint_widening
from herdctl.train.curriculum import PromotionTracker
from herdctl.train.display import Snapshot, TrainingDisplay
from herdctl.train.eval_bookkeeping import EvalBookkeepingMixin
from herdctl.train.model import build_model
from herdctl.train.normalize import ReturnNormalizer
from herdctl.train.plan import TrainingPlan, short_levels

log = logging.getLogger("herdctl.train")


# -- the run ------------------------------------------------------------------------------------------------
@dataclass
class TrainResult:
    """What a finished (or stopped) training run reached."""

    run_dir: Path
    level: int  # index of the last level trained
    agent_steps: int
    wall_s: float
    checkpoint: Path | None

    @property
    def agent_steps_per_s(self) -> float:
        return self.agent_steps / self.wall_s if self.wall_s > 0 else 0.0


def open_train_log(run: RunFolder, checkpoint: Path | None = None) -> McapLogWriter:
    """The attempt's MCAP log (``train.mcap``, ``train-<n>.mcap`` after resumes) with a first message on
    ``/train/run`` (run id, attempt, the checkpoint it continues from) flushed to disk at once."""
    attempt = run.manifest.attempts
    name = formats.train_log_name(attempt)
    mcap = McapLogWriter(
        run.log_path(name), metadata={"run_id": run.run_id, "attempt": str(attempt)}, overwrite=attempt > 1
    )
    start: dict[str, Any] = {"run_id": run.run_id, "attempt": attempt, "resumed_from": None}
    if checkpoint is not None:
        state = read_state(checkpoint)
        start.update(
            resumed_from=checkpoint.name,
            agent_steps=int(state.get("agent_steps", 0)),
            next_level=next_level(state, checkpoint) + 1,
        )
    mcap.write_metrics(formats.TRAIN_RUN, start, 0.0)
    mcap.flush()
    return mcap


class Trainer(EvalBookkeepingMixin):
    """One training run: the environment, the model and the curriculum loop.

    A resumed run is a continuation: a checkpoint holds every state that decides the run's future (the
    weights, Adam's moments, the NumPy, torch and Python random streams, the return normaliser's
    statistics and running returns, the curriculum level to train next and its promotion tally, the
    periodic checkpoint and episode counters, and every world's episode in progress with the model's last
    observations), and checkpoints are taken at rollout boundaries only, so a run resumed from any of its
    checkpoints ends with the same weights, bit for bit, as the run left alone. A Ctrl-C or SIGTERM
    mid-rollout writes ``interrupted.zip`` from the last boundary (the steps since are trained again on
    resume). Only the MCAP log differs: the resumed attempt writes ``train-<n>.mcap``, and an episode being
    sampled into the log at the checkpoint is not written. With ``env.backend=pybullet`` the episodes in
    progress cannot be captured (the engine's bodies): a resumed run starts new episodes at the saved
    scenario counters, its weights otherwise restored.

    :param plan: the validated configuration.
    :param run: the run folder (manifest, checkpoints, logs).
    :param resume_from: a checkpoint of this run to continue from.
    :param init_from: a checkpoint (of any run) whose weights start this one.
    :param mcap: the attempt's MCAP log (default: opened by :meth:`run`).
    """

    def __init__(
        self,
        plan: TrainingPlan,
        run: RunFolder,
        resume_from: Path | None = None,
        init_from: Path | None = None,
        mcap: McapLogWriter | None = None,
    ) -> None:
        self.plan = plan
        self.run_folder = run
        self.mcap = mcap
        self.ui: TrainingDisplay | None = None  # the progress display, while the curriculum runs
        self.outputs: SB3Outputs | None = None  # SB3's output formats (train.log.formats), while it runs
        th.set_num_threads(plan.algo.torch_threads)
        # Each slot's observation is [the drone's own observation | its world's global state]: the actor
        # reads the first part only, the centralised critic all of it (herdctl.train.policy).
        if not plan.env.obs.active_flag:
            raise ConfigError("obs.active_flag=false: training needs the active flag to mask padded slots")
        self.herding = HerdingVecEnv(
            plan.env,
            plan.algo.n_worlds,
            seed=plan.seed,
            global_state_in_obs=True,
            processes=plan.algo.env_processes,
            local_share=plan.algo.env_main_share,
        )
        try:
            self._setup(resume_from, init_from)
        except BaseException:
            self.herding.close()  # no worker process outlives a trainer that failed to start
            raise

    def _setup(self, resume_from: Path | None, init_from: Path | None) -> None:
        plan = self.plan
        self.herding.set_task(plan.tasks[plan.curriculum.start_level])
        self.vec = (
            ReturnNormalizer(self.herding, gamma=plan.algo.gamma)
            if plan.algo.normalize_returns
            else self.herding
        )
        start = plan.curriculum.start_level
        self.state: dict[str, Any] = {
            "level": start,  # the level being trained (or last finished, once next_level moves past it)
            "next_level": start,  # the level a run resumed from this state trains next
            "agent_steps": 0,
            "tracker": None,  # the promotion tally of the level in progress
            # Weights from a checkpoint need no imitation warm start; a fresh run with a teacher gets one.
            "pretrained": init_from is not None or plan.train.pretrain.teacher is None,
            "actor_frozen_updates": 0,  # PPO updates left with the actor held (after the warm start)
            "actor_held": False,
        }
        every = plan.train.checkpoint_every
        self.counters: dict[str, Any] = {
            "next_checkpoint": every,  # agent-steps past which the next periodic checkpoint is due
            "checkpoint_due": False,  # one is due at the next rollout boundary
            "episode_count": 0,  # episodes world 0 finished (which ones the log samples)
            "updates": 0,  # PPO updates (which ones are logged)
            "wall_s": 0.0,  # training wall seconds at the boundary, summed over attempts
            # agent-steps per training second over the last logged whole PPO cycles (None before any): the
            # progress display's rate after a resume until the attempt has one of its own
            "agent_steps_per_s": None,
        }
        # Evaluation during training (train.eval): its counters are checkpointed with the others, so a
        # resumed run evaluates at the same points and keeps the same best.
        self._start_evals()
        self.model = self._new_model()
        if resume_from is not None:
            self._restore(resume_from)
        elif init_from is not None:
            self._init_weights(init_from)
            # Its critic is the other run's, or fresh: without a hold, its first advantages move the actor.
            self._hold_actor_for(self.plan.train.init_critic_updates)
        self._wall_base = float(self.counters.get("wall_s", 0.0))
        self._clock = time.perf_counter()
        self.boundary = self._capture()

    @property
    def actor_frozen_updates(self) -> int:
        """PPO updates left with the actor held after the imitation warm start."""
        return int(self.state["actor_frozen_updates"])

    @actor_frozen_updates.setter
    def actor_frozen_updates(self, value: int) -> None:
        self.state["actor_frozen_updates"] = int(value)

    @property
    def actor_held(self) -> bool:
        """Whether the actor's weights are frozen (:meth:`_hold_actor`)."""
        return bool(self.state["actor_held"])

    # -- model -------------------------------------------------------------------------------------------
    def _new_model(self) -> PPO:
        return build_model(self.plan, self.vec, self.herding)

    def _load_zip(self, path: Path) -> tuple[dict[str, Any], dict[str, Any]]:
        check_checkpoint(path, self.plan)
        return load_zip(path)

    def _init_weights(self, path: Path) -> None:
        """A new run from another's weights (``init_from``): the policy and the return normaliser's
        statistics; the optimizer, random streams and counters are this run's own. A checkpoint trained
        without inputs this config adds (``obs.goal``) starts it with zero weights on them
        (:mod:`herdctl.train.widen`)."""
        saved = check_checkpoint(path, self.plan, widen=True)
        _, params = load_zip(path)
        spread = checkpoint_widening(saved, self.plan)
        policy = params["policy"]
        if spread is not None:
            policy = spread.widen(policy)
            log.info(
                "init_from %s: its networks read no %s; those inputs start with zero weights",
                path,
                ", ".join(spread.added),
            )
        self.model.policy.load_state_dict(policy)
        if isinstance(self.vec, ReturnNormalizer) and saved.get("return_rms"):
            set_return_rms(self.vec, saved["return_rms"])

    def _restore(self, path: Path) -> None:
        """Continue from checkpoint ``path`` of this run: everything :class:`Boundary` holds."""
        data, params = self._load_zip(path)
        saved = read_state(path)
        arrays = read_arrays(path)
        restore_model(self.model, data, params)
        restore_episodes(path, self.herding, self.model, saved, arrays)
        if isinstance(self.vec, ReturnNormalizer):
            restore_normalizer(self.vec, saved, arrays)
        self.state.update(
            level=int(saved["level"]),
            next_level=next_level(saved, path),
            agent_steps=int(saved["agent_steps"]),
            tracker=saved.get("tracker"),
            pretrained=bool(saved.get("pretrained", True)),
            actor_frozen_updates=int(saved.get("actor_frozen_updates", 0)),
            actor_held=bool(saved.get("actor_held", False)),
        )
        if self.state["next_level"] != int(saved["level"]):
            self.state["tracker"] = None  # a finished level's tally is not the next level's
        self.counters.update(saved.get("counters", {}))
        if "counters" not in saved:
            every = self.plan.train.checkpoint_every
            self.counters["next_checkpoint"] = (
                (self.state["agent_steps"] // every + 1) * every if every else 0
            )
        if self.evaluator is not None and "next_eval" not in saved.get("counters", {}):
            every = self.plan.train.eval.every  # a checkpoint of a revision without train.eval
            self.counters["next_eval"] = (self.state["agent_steps"] // every + 1) * every
        self._hold_actor(self.state["actor_held"])
        restore_rng(saved, arrays)  # last: nothing may draw from the streams after them

    # -- rollout boundaries and checkpoints ------------------------------------------------------------------
    def _capture(self) -> Boundary:
        """The state now (call it at a rollout boundary), copied."""
        self.counters["wall_s"] = self.wall_s
        return capture(self.model, self.vec, self.herding, self.state, self.counters)

    def _rewind(self, boundary: Boundary) -> None:
        """Put the model back at ``boundary`` (to write it after an interrupt cut a rollout short)."""
        rewind(self.model, boundary)

    def snapshot(self, level_steps: int) -> Snapshot:
        """Where the run stands now, for the display: the level, its agent-steps (``level_steps``, the
        promotion tally's), the run's agent-steps and wall seconds over all attempts."""
        return Snapshot(
            level=int(self.state["level"]),
            level_steps=int(level_steps),
            agent_steps=int(self.state["agent_steps"]),
            wall_s=self.wall_s,
            evals_wall_s=float(self.counters.get("evals_wall_s", 0.0)),
            evals=int(self.counters.get("evals", 0)),
        )

    @property
    def wall_s(self) -> float:
        """Training wall seconds so far, over all attempts (each resumed attempt adds its own to the seconds
        its checkpoint recorded; the time an interrupted attempt ran past that checkpoint is not counted)."""
        return self._wall_base + time.perf_counter() - self._clock

    def at_rollout_boundary(self) -> None:
        """Called before every rollout: evaluate if an evaluation is due (``train.eval``), keep the state for
        an interrupt, write ``best.zip`` if the evaluation was the best so far, and write a periodic
        checkpoint if one is due."""
        best = False
        if self.evaluator is not None and self.counters["eval_due"]:
            self.counters["eval_due"] = False
            best = self._periodic_eval()
        self.boundary = self._capture()
        if best:
            self.write("best.zip", self.boundary, extra={"best_eval": self._best_record()})
        if self.counters["checkpoint_due"]:
            self.counters["checkpoint_due"] = False
            self.boundary.counters["checkpoint_due"] = False
            self._periodic_checkpoint()

    def _periodic_checkpoint(self) -> None:
        steps = self.state["agent_steps"]
        self.write(f"herdctl_{steps}_steps.zip", self.boundary)
        periodic = sorted(
            self.run_folder.checkpoints_dir.glob("herdctl_*_steps.zip"),
            key=lambda p: int(p.stem.split("_")[1]),
        )
        for old in periodic[: -self.plan.train.keep_checkpoints]:
            old.unlink(missing_ok=True)
        self.run_folder.update(timesteps=steps)

    def write(
        self, name: str, boundary: Boundary, rewind: bool = False, extra: dict[str, Any] | None = None
    ) -> Path:
        """Write checkpoint ``name`` of ``boundary`` (``rewind``: the model has moved on since, put it back
        first; ``extra``: more JSON state). A level checkpoint (``level-<k>-...``) is never rewritten."""
        if rewind:
            self._rewind(boundary)
        state, arrays = checkpoint_contents(boundary, self.plan, self.herding, extra)
        path = self.run_folder.checkpoints_dir / name
        return save_checkpoint(self.model, path, state, arrays, overwrite=not name.startswith("level-"))

    # -- imitation warm start ------------------------------------------------------------------------------
    def pretrain(self, mcap: McapLogWriter | None = None) -> list[float]:
        """Behaviour-clone the actor on the teacher (``train.pretrain``,
        :func:`herdctl.train.imitation.warm_start`), then hold it for the first ``critic_updates`` PPO
        updates so the critic learns the imitated policy's values before the actor moves. Returns the
        per-epoch losses (also logged to ``/train/pretrain``)."""
        from herdctl.train.imitation import warm_start

        losses = warm_start(self.plan, self.model.policy, self.herding.actor_obs_dim, mcap)
        self._hold_actor_for(self.plan.train.pretrain.critic_updates)
        self.state["pretrained"] = True
        return losses

    def _hold_actor_for(self, updates: int) -> None:
        """Hold the actor for the next ``updates`` PPO updates (none: it trains), so the critic learns the
        start policy's values first; the callback frees it when they are spent."""
        self.actor_frozen_updates = updates
        self._hold_actor(updates > 0)

    def _hold_actor(self, hold: bool) -> None:
        """Freeze (or free) the actor's weights and log std; the critic trains either way."""
        policy = self.model.policy
        for module in (policy.mlp_extractor.policy_net, policy.action_net):
            for p in module.parameters():
                p.requires_grad_(not hold)
        policy.log_std.requires_grad_(not hold)
        self.state["actor_held"] = hold

    # -- the curriculum loop -----------------------------------------------------------------------------
    def run(self) -> TrainResult:
        """Train through the curriculum, once: the environment's worker processes end with it. A Ctrl-C or
        SIGTERM (:mod:`herdctl.tracking.signals`) writes ``interrupted.zip`` from the last rollout boundary,
        closes the MCAP log and marks the run interrupted."""
        try:
            with stop_signals(), contextlib.ExitStack() as stack:
                if self.mcap is None:
                    self.mcap = stack.enter_context(open_train_log(self.run_folder))
                return self._run(self.mcap)
        finally:
            self.herding.close()

    def _run(self, mcap: McapLogWriter) -> TrainResult:
        plan, run = self.plan, self.run_folder
        levels = plan.curriculum.levels
        started = time.perf_counter()
        last: Path | None = None
        start = dataclasses.replace(
            self.snapshot(int((self.state["tracker"] or {}).get("timesteps", 0))),
            level=min(int(self.state["next_level"]), len(levels) - 1),
        )
        display = TrainingDisplay(
            plan,
            run.path,
            start,
            mode=plan.train.display,
            interval_s=plan.train.display_every,
            prior_rate=self.counters.get("agent_steps_per_s"),
        )
        attempt = run.manifest.attempts
        outputs = SB3Outputs(plan.train.log.formats, run.logs_dir, "" if attempt == 1 else f"-{attempt}")
        with display as ui, outputs:
            self.ui, self.outputs = ui, outputs
            sb3 = McapKVWriter(mcap, formats.TRAIN_SB3, agent_steps=lambda: int(self.state["agent_steps"]))
            self.model.set_logger(Logger(folder=None, output_formats=[sb3]))
            callback = CurriculumCallback(self, mcap, ui)
            short = {k: need for k, _, need in short_levels(plan)}
            try:
                if not self.state["pretrained"]:
                    self.pretrain(mcap)
                    self.boundary = self._capture()
                    last = self.write("pretrained.zip", self.boundary)
                # train.pretrain.only: the cloned actor is the run's result, no level trains
                end = self.state["next_level"] if plan.train.pretrain.only else plan.curriculum.end
                for k in range(self.state["next_level"], end):
                    level = levels[k]
                    self.state.update(level=k, next_level=k)
                    self.herding.set_task(plan.tasks[k])
                    tracker = PromotionTracker(level.promotion)
                    if self.state["tracker"] is not None:  # resumed inside this level
                        tracker.load_state(self.state["tracker"])
                    callback.start_level(k, tracker)
                    run.update(level=k, level_name=level.name, timesteps=self.state["agent_steps"])
                    log.info("level %d/%d %s: %s", k + 1, len(levels), level.name, level.phase)
                    if k in short:
                        log.warning(
                            "level %s: its budget, %s agent-steps, is less than one episode for each of the "
                            "%d worlds (%s agent-steps at %s s and its mean drone count): it ends before "
                            "most of its episodes can reach their time limit",
                            level.name,
                            f"{level.promotion.max_timesteps:,}",
                            plan.algo.n_worlds,
                            f"{short[k]:,}",
                            f"{plan.tasks[k].termination.episode_seconds:g}",
                        )
                    self.model.learn(
                        total_timesteps=2**62,
                        callback=callback,
                        reset_num_timesteps=False,
                        progress_bar=False,
                    )
                    ui.level_ended(
                        self.snapshot(tracker.timesteps),
                        tracker.mastered,
                        tracker.success_rate,
                        tracker.episodes,
                    )
                    # The level is over: its outcome goes to the manifest first (a kill -9 before the
                    # checkpoint replays the level's end from the last boundary and records the same), then
                    # its checkpoint, which names the next level; no periodic one is due any more. Stop
                    # signals wait, so that an interrupt never leaves a finished level without its file.
                    with deferred_stops():
                        run.update(
                            extra={
                                f"level_{k + 1}": {
                                    "name": level.name,
                                    "mastered": tracker.mastered,
                                    "success_rate": tracker.success_rate,
                                    "episodes": tracker.episodes,
                                    "agent_steps": tracker.timesteps,
                                }
                            }
                        )
                        self.state.update(tracker=None, next_level=k + 1)
                        self.counters["checkpoint_due"] = False
                        self.boundary = self._capture()
                        last = self.write(
                            plan.curriculum.checkpoint_name(k),
                            self.boundary,
                            extra={"finished_level_tally": tracker.state()},
                        )
                if self._final_eval_due():
                    # A last point at the run's end (after the last level's checkpoint: a run stopped
                    # during it evaluates again on resume, the same), so the curve ends at the final weights.
                    best = self._periodic_eval(final=True)
                    self.boundary = self._capture()
                    if best:
                        self.write("best.zip", self.boundary, extra={"best_eval": self._best_record()})
                with deferred_stops():
                    last = self.write("final.zip", self.boundary)
            except KeyboardInterrupt:
                with deferred_stops():  # a second Ctrl-C waits for this checkpoint
                    last = self.write("interrupted.zip", self.boundary, rewind=True)
                    log.info(
                        "interrupted: %s holds the last rollout boundary (%s agent-steps, level %d)",
                        last.name,
                        f"{self.boundary.state['agent_steps']:,}",
                        int(self.boundary.state["next_level"]) + 1,
                    )
                raise
            finally:
                # The manifest's wall time is the run's, over all attempts (each resumed attempt adds its
                # own to the seconds its checkpoint recorded), beside this attempt's own.
                wall = time.perf_counter() - started
                total = self.wall_s
                with deferred_stops():
                    run.update(
                        timesteps=self.boundary.state["agent_steps"],
                        extra={
                            "agent_steps_per_s": self.state["agent_steps"] / total if total > 0 else 0.0,
                            "wall_s": total,
                            "attempt_wall_s": wall,
                        },
                    )
        return TrainResult(run.path, self.state["level"], self.state["agent_steps"], total, last)
