"""``herdctl train``: PPO over the curriculum, with checkpoints, MCAP logs and a tracked run folder.

Read top to bottom it is the algorithm: build the environment and the model, then for every curriculum
level set the task, learn until the level is mastered or its budget spent, and checkpoint; log every update;
evaluate on fixed dev-split scenarios every ``train.eval.every`` agent-steps
(:mod:`herdctl.train.periodic_eval`).
Checkpoints are taken at rollout boundaries and hold everything that decides the run's future, so that
``resume`` continues a run exactly as it would have gone on (:class:`Trainer`); everything that can fail is
checked before a run folder is made (:func:`validate_training`). The plan (the validated config, each level's
task, the estimated memory) is :mod:`herdctl.train.plan`; what runs inside ``PPO.learn`` (agent-steps,
promotion, logging) is :mod:`herdctl.train.callback`.
"""

from __future__ import annotations

import contextlib
import copy
import dataclasses
import logging
import random
import sys
import time
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch as th
from gymnasium import spaces
from omegaconf import DictConfig
from stable_baselines3 import PPO
from stable_baselines3.common.logger import Logger

from herdctl.env import HerdingVecEnv
from herdctl.env.layout import observation_layout
from herdctl.env.memory import slot_size
from herdctl.errors import ConfigError
from herdctl.memory import require_memory
from herdctl.tracking import McapLogWriter, RunFolder, formats
from herdctl.tracking.checkpoint import (
    CheckpointError,
    check_layout,
    checkpoints_by_recency,
    layout_record,
    load_zip,
    next_level,
    read_arrays,
    read_state,
    remove_partial_writes,
    save_checkpoint,
)
from herdctl.tracking.sb3 import McapKVWriter, SB3Outputs
from herdctl.tracking.signals import deferred_stops, stop_signals
from herdctl.train.buffer import WorldStepRolloutBuffer
from herdctl.train.callback import CurriculumCallback
from herdctl.train.config import AlgoConfig
from herdctl.train.curriculum import PromotionTracker
from herdctl.train.display import Snapshot, TrainingDisplay
from herdctl.train.normalize import ReturnNormalizer
from herdctl.train.periodic_eval import PeriodicEvaluator
from herdctl.train.plan import (
    SIZE_KEYS,
    TrainingPlan,
    plan_training,
    policy_kwargs,
    training_memory,
    training_memory_line,
)
from herdctl.train.policy import SharedActorCentralCriticPolicy
from herdctl.train.ppo import HerdingPPO
from herdctl.world.drones import StateNotRestorable

log = logging.getLogger("herdctl.train")


# -- checks before anything is made ------------------------------------------------------------------------
def check_checkpoint(path: str | Path, plan: TrainingPlan) -> dict[str, Any]:
    """The state of checkpoint ``path`` if it can start or continue a run of ``plan``: readable, of the same
    observation layout, and with networks of the config's shapes. :class:`CheckpointError` names the
    first difference. Nothing is built but the policy's networks."""
    path = Path(path)
    state = read_state(path)
    actor = observation_layout(plan.env.obs, plan.env.world)
    check_layout(path, state, actor, "use a config with its env and obs groups")
    data, params = load_zip(path)
    slot = slot_size(plan.env)
    shape = getattr(data.get("observation_space") if data else None, "shape", None)
    if shape != (slot,):
        raise CheckpointError(
            f"checkpoint {path} expects observations of shape {shape}, this config makes ({slot},): "
            "the global state's layout differs (env or obs group)"
        )
    policy = SharedActorCentralCriticPolicy(
        spaces.Box(-1.0, 1.0, (slot,), dtype=np.float32),
        spaces.Box(-1.0, 1.0, (2,), dtype=np.float32),
        lambda _: plan.algo.learning_rate,
        **policy_kwargs(plan.algo, actor.size),
    )
    try:
        policy.load_state_dict(params["policy"])
    except (KeyError, RuntimeError) as exc:
        detail = str(exc).strip().splitlines()
        first = detail[1].strip() if len(detail) > 1 else detail[0] if detail else type(exc).__name__
        raise CheckpointError(
            f"checkpoint {path}'s networks do not fit this config's "
            f"algo.actor_net={list(plan.algo.actor_net)}, algo.critic_net={list(plan.algo.critic_net)}, "
            f"algo.activation={plan.algo.activation}: {first}"
        ) from exc
    return state


def validate_training(cfg: DictConfig | dict[str, Any]) -> TrainingPlan:
    """Everything a new run checks before its folder is made: the config (:func:`plan_training`), an
    ``init_from`` checkpoint (:func:`check_checkpoint`) and the memory it needs."""
    plan = plan_training(cfg)
    if not plan.env.obs.active_flag:
        raise ConfigError("obs.active_flag=false: training needs the active flag to mask padded slots")
    require_memory(training_memory(plan), "this training run", plan.config, SIZE_KEYS)
    init_from = plan.config.get("init_from")
    if init_from:
        check_checkpoint(init_from, plan)
    return plan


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


def train(cfg: DictConfig, run_dir: Path, argv: Sequence[str] | None = None) -> TrainResult:
    """Train in ``run_dir`` (Hydra's job folder): a new run from the composed config.

    The run folder, its ``with`` block and the MCAP log (its header and a first message on disk at once)
    are made together with stop signals held, so a Ctrl-C or SIGTERM at any moment leaves the run marked
    interrupted and its log readable.
    """
    plan = validate_training(cfg)
    overrides = _hydra_overrides()
    init_from = plan.config.get("init_from")
    with stop_signals(), contextlib.ExitStack() as stack:
        with deferred_stops():
            run = RunFolder.create_at(
                run_dir,
                plan.name,
                plan.config,
                seed=plan.seed,
                argv=list(argv) if argv is not None else sys.argv,
                overrides=overrides,
            )
            stack.enter_context(run)
            mcap = stack.enter_context(open_train_log(run))
        log.info("run %s: %s", run.path, training_memory_line(plan))
        trainer = Trainer(plan, run, init_from=Path(init_from) if init_from else None, mcap=mcap)
        return trainer.run()


def resume(run_dir: str | Path, force: bool = False) -> TrainResult:
    """Continue a run that was interrupted, failed or killed, from its newest readable checkpoint, exactly
    as it would have gone on (see :class:`Trainer`). Everything that can fail is checked before the run is
    touched; the resumed run logs to the console and appends to its ``herdctl.log`` as a new one does."""
    from herdctl.config.hydra import job_logging

    folder = RunFolder.open(run_dir)
    folder.check_resumable(force=force)
    plan = plan_training(folder.load_config())
    require_memory(training_memory(plan), "this training run", plan.config, SIZE_KEYS)
    skipped: list[str] = []
    checkpoint = None
    for path, state in checkpoints_by_recency(folder.checkpoints_dir):
        if isinstance(state, dict):
            checkpoint = path
            break
        skipped.append(str(state))
    if checkpoint is not None:
        check_checkpoint(checkpoint, plan)
    with stop_signals(), job_logging(folder.path), contextlib.ExitStack() as stack:
        for problem in skipped:
            log.warning("skipping an unreadable checkpoint: %s", problem)
        with deferred_stops():
            run = RunFolder.resume(run_dir, force=force)
            stack.enter_context(run)
            remove_partial_writes(run.checkpoints_dir)
            mcap = stack.enter_context(open_train_log(run, checkpoint))
        if checkpoint is None:
            log.info(
                "resuming %s (attempt %d): no checkpoint, training from the start",
                run.path,
                run.manifest.attempts,
            )
        else:
            state = read_state(checkpoint)
            k = next_level(state, checkpoint)
            where = (
                f"level {k + 1}/{len(plan.curriculum.levels)} {plan.curriculum.levels[k].name}"
                if k < len(plan.curriculum.levels)
                else "every level done"
            )
            log.info(
                "resuming %s (attempt %d) from %s: %s, %s agent-steps",
                run.path,
                run.manifest.attempts,
                checkpoint.name,
                where,
                f"{int(state.get('agent_steps', 0)):,}",
            )
        log.info("run %s: %s", run.path, training_memory_line(plan))
        return Trainer(plan, run, resume_from=checkpoint, mcap=mcap).run()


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


def _hydra_overrides() -> list[str]:
    from hydra.core.hydra_config import HydraConfig

    try:
        return list(HydraConfig.get().overrides.task)
    except ValueError:  # not under Hydra (tests, plain Python)
        return []


# State of a PPO model that decides its future, beyond the policy's and optimizer's state dicts.
_MODEL_ATTRS = (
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


class Trainer:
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

    Args:
        plan: the validated configuration.
        run: the run folder (manifest, checkpoints, logs).
        resume_from: a checkpoint of this run to continue from.
        init_from: a checkpoint (of any run) whose weights start this one.
        mcap: the attempt's MCAP log (default: opened by :meth:`run`).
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
        }
        # Evaluation during training (train.eval): its counters are checkpointed with the others, so a
        # resumed run evaluates at the same points and keeps the same best.
        self.evaluator: PeriodicEvaluator | None = None
        if plan.train.eval.enabled:
            self.evaluator = PeriodicEvaluator(plan.env, plan.train.eval)
            self.counters.update(
                next_eval=plan.train.eval.every,  # agent-steps past which the next evaluation is due
                eval_due=False,  # one is due at the next rollout boundary
                evals=0,  # evaluations so far
                best_effectiveness=None,  # the best mean effectiveness at train.eval.best_at drones
                best_agent_steps=None,  # agent-steps of that evaluation (best.zip)
                evals_wall_s=0.0,  # of which spent in evaluations
                last_eval_steps=-1,  # agent-steps of the last evaluation (the run's end gets one if not)
            )
        self.model = self._new_model()
        if resume_from is not None:
            self._restore(resume_from)
        elif init_from is not None:
            self._init_weights(init_from)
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
        a = self.plan.algo
        rows = a.n_steps * self.vec.num_envs
        with warnings.catch_warnings():
            # SB3 asks for batch_size to divide n_steps x n_envs; the masked buffer minibatches the active
            # rows only, whose count varies, so that advice does not apply here.
            warnings.filterwarnings("ignore", message="You have specified a mini-batch size")
            return self._ppo(a, rows)

    def _ppo(self, a: AlgoConfig, rows: int) -> PPO:
        model = HerdingPPO(
            SharedActorCentralCriticPolicy,
            self.vec,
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
            seed=self.plan.seed,
            device="cpu",
            rollout_buffer_class=WorldStepRolloutBuffer,
            rollout_buffer_kwargs={
                "active_flag_index": self.herding.active_flag_index,
                "local_dim": self.herding.actor_obs_dim,
                "slots_per_world": self.herding.n_slots,
            },
            policy_kwargs=policy_kwargs(a, self.herding.actor_obs_dim),
            verbose=0,
        )
        model.rollout_threads = a.rollout_threads
        model.minibatch = a.minibatch
        model.active_flag_index = self.herding.active_flag_index
        return model

    def _load_zip(self, path: Path) -> tuple[dict[str, Any], dict[str, Any]]:
        check_checkpoint(path, self.plan)
        return load_zip(path)

    def _init_weights(self, path: Path) -> None:
        """A new run from another's weights (``init_from``): the policy and the return normaliser's
        statistics; the optimizer, random streams and counters are this run's own."""
        _, params = self._load_zip(path)
        self.model.policy.load_state_dict(params["policy"])
        saved = read_state(path)
        if isinstance(self.vec, ReturnNormalizer) and saved.get("return_rms"):
            rms = saved["return_rms"]
            self.vec.ret_rms.mean = np.asarray(rms["mean"], dtype=np.float64)
            self.vec.ret_rms.var = np.asarray(rms["var"], dtype=np.float64)
            self.vec.ret_rms.count = float(rms["count"])

    def _restore(self, path: Path) -> None:
        """Continue from checkpoint ``path`` of this run: everything :class:`Boundary` holds."""
        data, params = self._load_zip(path)
        saved = read_state(path)
        arrays = read_arrays(path)
        model = self.model
        model.set_parameters(params, exact_match=True, device="cpu")  # the policy and Adam's state
        for name in _MODEL_ATTRS:
            if name in data:
                setattr(model, name, data[name])
        env = {k.split("/", 1)[1]: v for k, v in arrays.items() if k.startswith("env/")}
        if env:
            try:
                self.herding.set_state(env)
            except ValueError as exc:
                raise CheckpointError(
                    f"checkpoint {path}: its episodes in progress do not fit: {exc}"
                ) from exc
        else:  # format 1, pybullet, or taken before the first reset: new episodes from the saved counters
            self.herding.set_episodes_started(saved.get("episodes_started", 0))
            model._last_obs = None
        if isinstance(self.vec, ReturnNormalizer):
            rms = self.vec.ret_rms
            if "normalizer/mean" in arrays:
                rms.mean = arrays["normalizer/mean"].copy()
                rms.var = arrays["normalizer/var"].copy()
                rms.count = float(arrays["normalizer/count"])
                self.vec.returns = arrays["normalizer/returns"].copy()
            elif saved.get("return_rms"):
                rms.mean = np.asarray(saved["return_rms"]["mean"], dtype=np.float64)
                rms.var = np.asarray(saved["return_rms"]["var"], dtype=np.float64)
                rms.count = float(saved["return_rms"]["count"])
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
        if "rng/torch" in arrays:  # last: nothing may draw from the streams after them
            th.set_rng_state(th.from_numpy(arrays["rng/torch"].copy()))
            kind, pos, has_gauss, gauss = saved["rng"]["numpy"]
            np.random.set_state(  # noqa: NPY002 - SB3's minibatches draw from the global stream
                (kind, arrays["rng/numpy"].copy(), pos, has_gauss, gauss)
            )
            version, internal, gauss_next = saved["rng"]["python"]
            random.setstate((version, tuple(internal), gauss_next))

    # -- rollout boundaries and checkpoints ------------------------------------------------------------------
    def _capture(self) -> Boundary:
        """The state now (call it at a rollout boundary), copied."""
        model = self.model
        self.counters["wall_s"] = self.wall_s
        attrs = {}
        for name in _MODEL_ATTRS:
            value = getattr(model, name, None)
            attrs[name] = value.copy() if isinstance(value, np.ndarray) else value
        normalizer = None
        if isinstance(self.vec, ReturnNormalizer):
            rms = self.vec.ret_rms
            normalizer = {
                "mean": np.array(rms.mean, dtype=np.float64),
                "var": np.array(rms.var, dtype=np.float64),
                "count": np.array(rms.count, dtype=np.float64),
                "returns": np.array(self.vec.returns, dtype=np.float64),
            }
        try:
            env = self.herding.get_state()
        except StateNotRestorable:
            env = None
        return Boundary(
            policy={k: v.detach().clone() for k, v in model.policy.state_dict().items()},
            optimizer=_clone_optimizer_state(model.policy.optimizer.state_dict()),
            model=attrs,
            rng={
                "torch": th.get_rng_state(),
                "numpy": np.random.get_state(),  # noqa: NPY002 - the global stream SB3's buffer draws from
                "python": random.getstate(),
            },
            env=env,
            normalizer=normalizer,
            state=copy.deepcopy(self.state),
            counters=dict(self.counters),
        )

    def _rewind(self, boundary: Boundary) -> None:
        """Put the model back at ``boundary`` (to write it after an interrupt cut a rollout short)."""
        model = self.model
        model.policy.load_state_dict(boundary.policy)
        model.policy.optimizer.load_state_dict(boundary.optimizer)
        for name, value in boundary.model.items():
            setattr(model, name, value)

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

    def _periodic_eval(self, final: bool = False) -> bool:
        """Evaluate the current actor on the fixed scenarios, log the point to ``/train/eval`` and keep the
        best; True if this point is the best so far (strictly better, as ``EvalCallback`` keeps its best).
        ``final``: the point at the run's end, after the last level."""
        assert self.evaluator is not None
        counters = self.counters
        wall, spent = self.wall_s, float(counters["evals_wall_s"])  # as the weights stand, before this one
        if self.ui is not None:
            self.ui.set_status(
                f"evaluating: {self.plan.train.eval.episodes} dev episodes at each of "
                f"{list(self.plan.train.eval.drone_counts or ())} drones"
            )
        point = self.evaluator.evaluate(self.model.policy)
        if self.ui is not None:
            self.ui.set_status("")
        counters["evals"] += 1
        counters["evals_wall_s"] = spent + point.eval_s
        counters["last_eval_steps"] = int(self.state["agent_steps"])
        score = point.effectiveness[self.plan.train.eval.best_at]
        best = counters["best_effectiveness"] is None or score > counters["best_effectiveness"]
        if best:
            counters.update(best_effectiveness=score, best_agent_steps=int(self.state["agent_steps"]))
        level = int(self.state["level"])
        message = self.evaluator.message(
            point,
            agent_steps=int(self.state["agent_steps"]),
            wall_s=wall,
            evals_wall_s=spent,
            evaluation=int(counters["evals"]),
            final=final,
            level=level + 1,
            level_name=self.plan.curriculum.levels[level].name,
            best=best,
            best_effectiveness=counters["best_effectiveness"],
            best_agent_steps=counters["best_agent_steps"],
        )
        if self.mcap is not None:
            self.mcap.write_metrics(formats.TRAIN_EVAL, message, self.mcap.elapsed_s())
        if self.outputs is not None:
            self.outputs.write("eval", message, int(self.state["agent_steps"]), keep_namespaces=False)
        counts = ", ".join(f"{c}: {point.effectiveness[c]:.1f} %" for c in self.plan.train.eval.drone_counts)
        log.info(
            "eval %d at %s agent-steps (%d dev episodes per count, %.0f s): %s%s",
            counters["evals"],
            f"{self.state['agent_steps']:,}",
            self.plan.train.eval.episodes,
            point.eval_s,
            counts,
            " (best so far: best.zip)" if best else "",
        )
        if best:
            self.run_folder.update(extra={"eval_best": self._best_record()})
        return best

    def _final_eval_due(self) -> bool:
        """Whether the run's end gets an evaluation: one of ``train.eval`` that has evaluated before (a run
        shorter than ``every`` gets none) and not yet at these agent-steps."""
        if self.evaluator is None or not self.counters["evals"]:
            return False
        return int(self.counters["last_eval_steps"]) != int(self.state["agent_steps"])

    def _best_record(self) -> dict[str, Any]:
        """What ``best.zip`` scored and on what (the manifest's ``extra.eval_best``)."""
        cfg = self.plan.train.eval
        return {
            "effectiveness": self.counters["best_effectiveness"],
            "agent_steps": self.counters["best_agent_steps"],
            "drone_count": cfg.best_at,
            "episodes": cfg.episodes,
            "split": "dev",
            "seed": cfg.seed,
            "episode_seconds": cfg.episode_seconds,
            "shield": self.plan.env.world.shield.label,
            "checkpoint": "best.zip",
        }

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
        st = boundary.state
        levels = self.plan.curriculum.levels
        nxt = int(st["next_level"])
        kind, _, pos, has_gauss, gauss = boundary.rng["numpy"]
        version, internal, gauss_next = boundary.rng["python"]
        state = {
            "config": self.plan.config,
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
                else self.herding.episodes_started.tolist()
            ),
            "episodes_in_progress": boundary.env is not None,
            "observation_layout": layout_record(self.herding.layout),
            "actor_obs_dim": self.herding.actor_obs_dim,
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
        path = self.run_folder.checkpoints_dir / name
        return save_checkpoint(self.model, path, state, arrays, overwrite=not name.startswith("level-"))

    # -- imitation warm start ------------------------------------------------------------------------------
    def pretrain(self, mcap: McapLogWriter | None = None) -> list[float]:
        """Behaviour-clone the actor on the teacher (``train.pretrain``), then hold it for the first
        ``critic_updates`` PPO updates so the critic learns the imitated policy's values before the actor
        moves. Returns the per-epoch losses (also logged to ``/train/pretrain``)."""
        from herdctl.control import CBFController
        from herdctl.train.imitation import clone_actor, collect_demonstrations, merge

        cfg = self.plan.train.pretrain
        started = time.perf_counter()
        task = self.plan.env.task  # the run's own drone range and terminations, not the first level's
        steps = max(1, int(round(cfg.seconds * self.plan.env.world.env.control_hz)))
        policy = self.model.policy
        actor = _LocalActor(policy, self.herding.actor_obs_dim)
        losses: list[float] = []
        demos = None
        for round_ in range(cfg.dagger_rounds + 1):
            fresh = collect_demonstrations(
                self.plan.env,
                task,
                CBFController(),
                cfg.worlds,
                steps,
                cfg.every,
                seed=self.plan.seed + 7919 * (round_ + 1),
                student=actor if round_ else None,
            )
            demos = fresh if demos is None else merge(demos, fresh)
            losses += clone_actor(
                actor, demos, cfg.epochs, cfg.batch_size, cfg.learning_rate, self.plan.seed + round_
            )
        assert demos is not None
        with th.no_grad():
            policy.log_std.fill_(cfg.log_std)
        self.actor_frozen_updates = cfg.critic_updates
        self._hold_actor(self.actor_frozen_updates > 0)
        self.state["pretrained"] = True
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
            plan, run.path, start, mode=plan.train.display, interval_s=plan.train.display_every
        )
        attempt = run.manifest.attempts
        outputs = SB3Outputs(plan.train.log.formats, run.logs_dir, "" if attempt == 1 else f"-{attempt}")
        with display as ui, outputs:
            self.ui, self.outputs = ui, outputs
            sb3 = McapKVWriter(mcap, formats.TRAIN_SB3, agent_steps=lambda: int(self.state["agent_steps"]))
            self.model.set_logger(Logger(folder=None, output_formats=[sb3]))
            callback = CurriculumCallback(self, mcap, ui)
            try:
                if not self.state["pretrained"]:
                    self.pretrain(mcap)
                    self.boundary = self._capture()
                    last = self.write("pretrained.zip", self.boundary)
                for k in range(self.state["next_level"], plan.curriculum.end):
                    level = levels[k]
                    self.state.update(level=k, next_level=k)
                    self.herding.set_task(plan.tasks[k])
                    tracker = PromotionTracker(level.promotion)
                    if self.state["tracker"] is not None:  # resumed inside this level
                        tracker.load_state(self.state["tracker"])
                    callback.start_level(k, tracker)
                    run.update(level=k, level_name=level.name, timesteps=self.state["agent_steps"])
                    log.info("level %d/%d %s: %s", k + 1, len(levels), level.name, level.phase)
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


def _clone_optimizer_state(state: dict[str, Any]) -> dict[str, Any]:
    """A copy of an optimizer's ``state_dict()`` whose tensors (Adam's moments) are cloned (``deepcopy``
    takes 50 ms for the default networks' Adam state, this a fraction of a millisecond)."""
    return {
        "state": {
            key: {name: v.clone() if isinstance(v, th.Tensor) else v for name, v in moments.items()}
            for key, moments in state["state"].items()
        },
        "param_groups": [{**group, "params": list(group["params"])} for group in state["param_groups"]],
    }


class _LocalActor(th.nn.Module):
    """The policy's actor as a module from the local observation to the action mean (what imitation fits)."""

    def __init__(self, policy: SharedActorCentralCriticPolicy, actor_obs_dim: int) -> None:
        super().__init__()
        self.body = policy.mlp_extractor.policy_net
        self.head = policy.action_net
        self.actor_obs_dim = actor_obs_dim

    def forward(self, obs: th.Tensor) -> th.Tensor:
        return self.head(self.body(obs[..., : self.actor_obs_dim]))
