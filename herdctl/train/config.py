"""Typed configuration of training: PPO hyperparameters (``conf/algo/``) and the run's own settings.

The schemas write no defaults: :func:`herdctl.config.defaults.conf_defaults` takes them from the presets the
default config picks (``conf/algo/ppo.yaml``, ``conf/train/default.yaml``), where each key's unit and source
are, so ``AlgoConfig()`` in Python is the README's setup.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

from herdctl.config.defaults import conf_defaults
from herdctl.config.mapping import require, require_at_least, require_non_negative, require_positive
from herdctl.config.schema import MAX_DRONES, MIN_DRONES
from herdctl.errors import ConfigError
from herdctl.progress import DISPLAY_MODES
from herdctl.world.scenario import SPLITS

ACTIVATIONS = ("tanh", "relu")
MINIBATCHES = ("world_steps", "rows")  # herdctl.train.buffer.WorldStepRolloutBuffer.world_step_batches


@dataclass(frozen=True)
@conf_defaults("algo")
class AlgoConfig:
    """PPO with parameter sharing (MAPPO practice, docs/facts.md section 5); names as in SB3's ``PPO``. The
    keys,
    their units and defaults: ``conf/algo/ppo.yaml``."""

    n_worlds: int
    n_steps: int
    batch_size: int
    n_epochs: int
    learning_rate: float
    gamma: float
    gae_lambda: float
    clip_range: float
    ent_coef: float
    vf_coef: float
    max_grad_norm: float
    target_kl: float | None
    log_std_init: float
    ortho_init: bool
    actor_net: tuple[int, ...]
    critic_net: tuple[int, ...]
    activation: str
    normalize_returns: bool
    torch_threads: int
    env_processes: int
    env_main_share: float
    rollout_threads: int | None
    minibatch: str

    def validate(self, prefix: str = "algo") -> None:
        require_at_least(
            self, prefix, 1, "n_worlds", "n_steps", "batch_size", "n_epochs", "torch_threads", "env_processes"
        )
        require_positive(self, prefix, learning_rate="")
        require(0 < self.gamma <= 1, f"{prefix}.gamma", self.gamma, "(0, 1]")
        require(0 <= self.gae_lambda <= 1, f"{prefix}.gae_lambda", self.gae_lambda, "[0, 1]")
        require_positive(self, prefix, clip_range="")
        require_non_negative(self, prefix, ent_coef="", vf_coef="")
        require_positive(self, prefix, max_grad_norm="")
        require(0 < self.env_main_share < 1, f"{prefix}.env_main_share", self.env_main_share, "(0, 1)")
        if self.rollout_threads is not None:
            require(
                self.rollout_threads >= 1, f"{prefix}.rollout_threads", self.rollout_threads, "null or >= 1"
            )
        if self.target_kl is not None:
            require(self.target_kl > 0, f"{prefix}.target_kl", self.target_kl, "null or > 0")
        for name in ("actor_net", "critic_net"):
            sizes = getattr(self, name)
            require(all(s >= 1 for s in sizes), f"{prefix}.{name}", list(sizes), "positive layer sizes")
        if self.minibatch not in MINIBATCHES:
            raise ConfigError(
                f"{prefix}.minibatch={self.minibatch!r} is unknown: allowed {', '.join(MINIBATCHES)}"
            )
        if self.activation not in ACTIVATIONS:
            raise ConfigError(
                f"{prefix}.activation={self.activation!r} is unknown: allowed {', '.join(ACTIVATIONS)}"
            )


PRETRAIN_TEACHERS: tuple[str, ...] = ("cbf", "strombom")


@dataclass(frozen=True)
@conf_defaults("train.pretrain")
class PretrainConfig:
    """Imitation warm start before the curriculum (:mod:`herdctl.train.imitation`); off unless a teacher."""

    teacher: str | None
    worlds: int
    seconds: float
    every: int
    epochs: int
    dagger_rounds: int
    batch_size: int
    learning_rate: float
    log_std: float
    critic_updates: int
    only: bool  # the run ends after the warm start: no PPO level

    def validate(self, prefix: str) -> None:
        if self.teacher is not None and self.teacher not in PRETRAIN_TEACHERS:
            allowed = ", ".join(PRETRAIN_TEACHERS)
            raise ConfigError(f"{prefix}.teacher={self.teacher!r} is unknown: allowed null (off), {allowed}")
        if self.only and self.teacher is None:
            raise ConfigError(f"{prefix}.only=true needs a teacher: {prefix}.teacher=cbf or strombom")
        require_at_least(self, prefix, 1, "worlds")
        require_positive(self, prefix, seconds="s")
        require_at_least(self, prefix, 1, "every", "epochs")
        require_at_least(self, prefix, 0, "dagger_rounds")
        require_at_least(self, prefix, 1, "batch_size")
        require_positive(self, prefix, learning_rate="")
        require_non_negative(self, prefix, critic_updates="")


EVAL_DRONES = 8  # [drones] the paper's headline drone count (section 4.2), the default periodic evaluation's


@dataclass(frozen=True)
@conf_defaults("train.eval")
class PeriodicEvalConfig:
    """Evaluation during training (:mod:`herdctl.train.periodic_eval`; rl-baselines3-zoo's ``EvalCallback``):
    every ``every`` agent-steps, at the next rollout boundary, the current actor plays the first ``episodes``
    scenarios of the dev split of ``seed`` (the same ones every time) at each of ``drone_counts``.

    ``drone_counts`` None means ``[8]``, or ``[drones.max]`` for a run with fewer slots; ``best_at`` None
    means 8 if it is evaluated, else the first count (:meth:`resolve`).
    """

    every: int
    episodes: int
    drone_counts: tuple[int, ...] | None
    best_at: int | None
    seed: int
    episode_seconds: float

    @property
    def enabled(self) -> bool:
        return self.every > 0

    def validate(self, prefix: str = "train.eval") -> None:
        require(self.every >= 0, f"{prefix}.every", self.every, "an integer >= 0 agent-steps (0: off)")
        size = SPLITS["dev"].size
        require(
            1 <= self.episodes <= size,
            f"{prefix}.episodes",
            self.episodes,
            f"an integer in [1, {size:,}], the scenarios of the dev split",
        )
        if self.drone_counts is not None:
            counts = list(self.drone_counts)
            require(
                len(counts) > 0 and all(MIN_DRONES <= c <= MAX_DRONES for c in counts),
                f"{prefix}.drone_counts",
                counts,
                f"null or a non-empty list of drone counts in [{MIN_DRONES}, {MAX_DRONES}]",
            )
            require(len(set(counts)) == len(counts), f"{prefix}.drone_counts", counts, "distinct counts")
        require(self.seed >= 0, f"{prefix}.seed", self.seed, "a non-negative integer")
        require_positive(self, prefix, episode_seconds="s")

    def resolve(self, drones_max: int, prefix: str = "train.eval") -> PeriodicEvalConfig:
        """This config with ``drone_counts`` and ``best_at`` filled in for a run of ``drones_max`` slots;
        :class:`ConfigError` if an evaluation that is on asks for more drones than the run has slots, or
        ``best_at`` is not one of the counts."""
        counts = self.drone_counts if self.drone_counts is not None else (min(EVAL_DRONES, drones_max),)
        best = self.best_at
        if best is None:
            best = EVAL_DRONES if EVAL_DRONES in counts else counts[0]
        require(best in counts, f"{prefix}.best_at", best, f"one of {prefix}.drone_counts {list(counts)}")
        if self.enabled and max(counts) > drones_max:
            raise ConfigError(
                f"{prefix}.drone_counts={list(counts)} is out of range: allowed counts <= drones.max "
                f"({drones_max}), the run's drone slots (or {prefix}.every=0: off)"
            )
        return dataclasses.replace(self, drone_counts=tuple(counts), best_at=best)


# The formats herdctl's training metrics go to (herdctl.tracking.sb3.LOG_FORMATS; not imported here, as
# that module imports Stable-Baselines3 and torch): the MCAP log, and SB3's own output formats beside it.
LOG_FORMATS: tuple[str, ...] = ("mcap", "tensorboard", "csv", "stdout")


@dataclass(frozen=True)
@conf_defaults("train.log")
class LogConfig:
    """Where training metrics go (``train.log``): every update's ``/train/metrics`` and every periodic
    evaluation's ``/train/eval``, at agent-steps."""

    formats: tuple[str, ...]  # mcap (always: herdctl report reads it), tensorboard, csv, stdout

    def validate(self, prefix: str = "train.log") -> None:
        formats = list(self.formats)
        unknown = [f for f in formats if f not in LOG_FORMATS]
        if unknown:
            raise ConfigError(
                f"{prefix}.formats: {unknown[0]!r} is unknown: allowed {', '.join(LOG_FORMATS)}"
            )
        if "mcap" not in formats:
            raise ConfigError(
                f"{prefix}.formats={formats} lacks mcap: the MCAP log is always written (herdctl report "
                f"reads it); list the others beside it, e.g. [mcap, tensorboard]"
            )
        if len(set(formats)) != len(formats):
            raise ConfigError(f"{prefix}.formats={formats} names a format twice")


@dataclass(frozen=True)
@conf_defaults("train")
class TrainConfig:
    """The training run's own settings (``conf/train/``): checkpoints, logs, display."""

    checkpoint_every: int
    keep_checkpoints: int
    trajectory_every: int
    trajectory_hz: float
    log_every: int
    display: str
    display_every: float  # [s] between plain progress lines
    log: LogConfig
    pretrain: PretrainConfig
    eval: PeriodicEvalConfig
    init_critic_updates: int  # [updates] a run from init_from weights holds its actor this many first updates

    def validate(self, prefix: str = "train") -> None:
        require_non_negative(self, prefix, checkpoint_every="")
        require_non_negative(self, prefix, init_critic_updates="")
        require(self.keep_checkpoints >= 1, f"{prefix}.keep_checkpoints", self.keep_checkpoints, ">= 1")
        require_non_negative(self, prefix, trajectory_every="")
        require_positive(self, prefix, trajectory_hz="Hz")
        require(self.log_every >= 1, f"{prefix}.log_every", self.log_every, ">= 1")
        if self.display not in DISPLAY_MODES:
            allowed = ", ".join(DISPLAY_MODES)
            raise ConfigError(f"{prefix}.display={self.display!r} is unknown: allowed {allowed}")
        require_positive(self, prefix, display_every="s")
        self.log.validate(f"{prefix}.log")
        self.pretrain.validate(f"{prefix}.pretrain")
        self.eval.validate(f"{prefix}.eval")
