"""The curriculum: levels, what makes an episode of a level a success, and when to promote.

Paper section 3.5: seven levels in three phases, formation x3 (drone spacing, tightening tolerance),
approach x2 (approach the herd and begin to surround it) and herding x2 (surround, keep cattle spacing).
A level is a list of Hydra overrides on top of the run's config (reward weights, termination thresholds,
drone count range, episode length: anything the task config holds), a success test judged on each
episode's end, and a promotion rule: a success rate over a window of episodes, with a step budget as a cap.

Two ways to judge an episode: on its final state (``spacing_tolerance``, ``approach_tolerance``,
``min_effectiveness``: herdctl's ring curriculum), or by how it ended (``success_ending``: the level's
``termination.success_*`` test ended it, as in the authors' code, ``gym_pybullet_drones/utils/
curriculum_learning.py``, where a level is passed after a tally of such endings: window 1, rate 1 and
``min_successes`` the tally).
"""

from __future__ import annotations

import dataclasses
from collections import deque
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from herdctl import metrics
from herdctl.config.mapping import (
    from_mapping,
    require,
    require_at_least,
    require_non_negative,
    require_positive,
)
from herdctl.errors import ConfigError

PHASES: tuple[str, ...] = ("formation", "approach", "herding")


@dataclass(frozen=True)
class SuccessConfig:
    """What makes an episode of a level a success, judged on its final state. Unset tests pass."""

    require_no_failure: bool = True  # the episode ended by its time limit or a success, not a failure
    spacing_tolerance: float | None = None  # [fraction of d*] every drone's nearest drone within this of d*
    approach_tolerance: float | None = None  # [m] every drone's nearest cow within this of the standoff
    standoff: float = 0.75  # [m] desired drone-cow distance (paper section 4.1: learned spacing ~0.75)
    min_effectiveness: float = 0.0  # [%] cows enclosed at the end
    success_ending: bool = False  # the level's success test (termination.success_*) ended the episode

    def validate(self, prefix: str) -> None:
        if self.spacing_tolerance is not None:
            require_positive(self, prefix, spacing_tolerance="")
        if self.approach_tolerance is not None:
            require_positive(self, prefix, approach_tolerance="m")
        require_non_negative(self, prefix, standoff="m")
        require(
            0 <= self.min_effectiveness <= 100,
            f"{prefix}.min_effectiveness",
            self.min_effectiveness,
            "a percentage in [0, 100]",
        )


@dataclass(frozen=True)
class PromotionConfig:
    """When a level is done: a windowed success rate, or its step budget spent."""

    window: int = 100  # [episodes] the success rate is measured over the last this many episodes
    success_rate: float = 0.8  # [-] promote once the windowed rate reaches this ...
    min_successes: int = (
        100  # [episodes] ... with at least this many successes in the level (authors: 100-600)
    )
    max_timesteps: int = 5_000_000  # [agent-steps] budget cap: move on anyway once spent (logged as such)

    def validate(self, prefix: str) -> None:
        require_at_least(self, prefix, 1, "window")
        require(0 < self.success_rate <= 1, f"{prefix}.success_rate", self.success_rate, "(0, 1]")
        require_non_negative(self, prefix, min_successes="")
        require_at_least(self, prefix, 1, "max_timesteps")


@dataclass(frozen=True)
class LevelConfig:
    """One curriculum level."""

    name: str
    phase: str
    overrides: tuple[str, ...] = ()  # Hydra overrides applied on top of the run's config
    success: SuccessConfig = field(default_factory=SuccessConfig)
    promotion: PromotionConfig = field(default_factory=PromotionConfig)

    def validate(self, prefix: str) -> None:
        if self.phase not in PHASES:
            raise ConfigError(f"{prefix}.phase={self.phase!r} is unknown: allowed {', '.join(PHASES)}")
        if not self.name or "/" in self.name:
            raise ConfigError(f"{prefix}.name={self.name!r} must be a non-empty name without '/'")
        bad = [o for o in self.overrides if "=" not in o]
        if bad:
            raise ConfigError(f"{prefix}.overrides: {bad[0]!r} is not of the form key=value")
        self.success.validate(f"{prefix}.success")
        self.promotion.validate(f"{prefix}.promotion")


@dataclass(frozen=True)
class CurriculumConfig:
    """The levels in order (``conf/curriculum/``) and where training starts."""

    levels: tuple[LevelConfig, ...] = ()
    start_level: int = 0  # [level index] e.g. to resume a later level from a checkpoint
    # [level index] the last level trained (inclusive), None: the last of the curriculum; e.g. a study of
    # one level (an ablation of formation-1 alone: start_level=0 stop_level=0)
    stop_level: int | None = None
    budget_scale: float = 1.0  # [-] every level's max_timesteps x this (smoke runs, quick studies)
    episode_scale: float = 1.0  # [-] every level's episode length x this (smoke runs: episodes that end)
    # conf/reward/ presets (reward.preset) whose weights the levels' overrides are written for; empty: any
    reward_presets: tuple[str, ...] = ()
    # named values the levels' overrides refer to as ${curriculum.vars.<name>}, so that one override changes
    # them in every level that uses them (e.g. curriculum.vars.enclosure=0); resolved when composed
    vars: Any = None

    def validate(self, prefix: str = "curriculum") -> None:
        if not self.levels:
            raise ConfigError(f"{prefix}.levels is empty: a curriculum needs at least one level")
        for k, level in enumerate(self.levels):
            level.validate(f"{prefix}.levels[{k}]")
        names = [level.name for level in self.levels]
        if len(set(names)) != len(names):
            raise ConfigError(f"{prefix}.levels: names must be unique, got {names}")
        require_positive(self, prefix, budget_scale="")
        require(0 < self.episode_scale <= 1, f"{prefix}.episode_scale", self.episode_scale, "(0, 1]")
        require(
            0 <= self.start_level < len(self.levels),
            f"{prefix}.start_level",
            self.start_level,
            f"a level index in [0, {len(self.levels) - 1}] ({len(self.levels)} levels)",
        )
        if self.stop_level is not None:
            require(
                self.start_level <= self.stop_level < len(self.levels),
                f"{prefix}.stop_level",
                self.stop_level,
                f"null or a level index in [start_level={self.start_level}, {len(self.levels) - 1}]",
            )

    @property
    def end(self) -> int:
        """One past the last level trained (``stop_level + 1``, or the number of levels)."""
        return len(self.levels) if self.stop_level is None else self.stop_level + 1

    def checkpoint_name(self, index: int) -> str:
        """``level-<k>-<name>.zip`` with k counted from 1, as in the run folder."""
        return f"level-{index + 1}-{self.levels[index].name}.zip"


def curriculum_config(data: dict[str, Any]) -> CurriculumConfig:
    """The validated curriculum of a composed config's ``curriculum`` mapping."""
    config = from_mapping(CurriculumConfig, data, "curriculum")
    config.validate()
    if config.budget_scale != 1.0:
        levels = tuple(
            dataclasses.replace(
                level,
                promotion=dataclasses.replace(
                    level.promotion,
                    max_timesteps=max(1, int(level.promotion.max_timesteps * config.budget_scale)),
                ),
            )
            for level in config.levels
        )
        config = dataclasses.replace(config, levels=levels)
    return config


def check_reward_preset(curriculum: CurriculumConfig, preset: str) -> None:
    """Refuse a reward preset the curriculum's levels are not written for (their overrides set its weights):
    one :class:`ConfigError` that names both."""
    allowed = curriculum.reward_presets
    if allowed and preset not in allowed:
        choices = " or ".join(f"reward={name}" for name in allowed)
        raise ConfigError(
            f"reward={preset} does not fit this curriculum: its levels set the weights of {choices} "
            f"(curriculum.reward_presets); choose one of those, or another curriculum (e.g. curriculum=ring)"
        )


def episode_success(
    success: SuccessConfig,
    failed: np.ndarray,
    drones_xy: np.ndarray,
    cattle_xy: np.ndarray,
    drone_mask: np.ndarray,
    d_star: float | np.ndarray,
    succeeded: np.ndarray | None = None,
) -> np.ndarray:
    """Which finished episodes count as successes of a level, ``(k,)`` bool.

    :param success: the level's test.
    :param failed: ``(k,)`` True where a failure (collision, isolation, lost herd, ...) ended the episode.
    :param drones_xy: final drone positions ``(k, D, 2)``, m.
    :param cattle_xy: final cow positions ``(k, n, 2)``, m.
    :param drone_mask: ``(k, D)`` bool, the drones that flew.
    :param d_star: the desired drone spacing of the level, m: one value, or ``(k,)`` one per episode (the
        ring preset's spacing follows each herd).
    :param succeeded: ``(k,)`` True where the level's success test ended the episode (its ending "success");
        needed with ``success.success_ending``.
    """
    ok = np.ones(len(failed), dtype=bool)
    if success.success_ending:
        if succeeded is None:
            raise ValueError("success_ending needs each episode's ending (succeeded)")
        ok &= np.asarray(succeeded, dtype=bool)
    if success.require_no_failure:
        ok &= ~np.asarray(failed, dtype=bool)
    if success.spacing_tolerance is not None:
        diff = drones_xy[:, :, None, :] - drones_xy[:, None, :, :]
        dist = np.hypot(diff[..., 0], diff[..., 1])
        pair = drone_mask[:, :, None] & drone_mask[:, None, :] & ~np.eye(drone_mask.shape[1], dtype=bool)
        nearest = np.where(pair, dist, np.inf).min(-1)
        ds = np.broadcast_to(np.asarray(d_star, dtype=float), (len(failed),))[:, None]
        within = np.abs(nearest - ds) <= success.spacing_tolerance * ds
        ok &= np.where(drone_mask, within, True).all(-1)
    if success.approach_tolerance is not None:
        diff = drones_xy[:, :, None, :] - cattle_xy[:, None, :, :]
        nearest_cow = np.hypot(diff[..., 0], diff[..., 1]).min(-1)
        within = np.abs(nearest_cow - success.standoff) <= success.approach_tolerance
        ok &= np.where(drone_mask, within, True).all(-1)
    if success.min_effectiveness > 0:
        ok &= metrics.effectiveness(drones_xy, cattle_xy, drone_mask) >= success.min_effectiveness
    return ok


class PromotionTracker:
    """Counts a level's episodes and steps and says when to promote.

    ``record`` takes the outcomes of episodes as they finish; ``add_steps`` the agent-steps spent.
    """

    def __init__(self, rule: PromotionConfig) -> None:
        self.rule = rule
        self.recent: deque[bool] = deque(maxlen=rule.window)
        self.episodes = 0
        self.successes = 0
        self.timesteps = 0

    def record(self, outcomes: np.ndarray) -> None:
        for outcome in np.asarray(outcomes, dtype=bool).tolist():
            self.recent.append(outcome)
        self.episodes += int(np.size(outcomes))
        self.successes += int(np.sum(outcomes))

    def add_steps(self, steps: int) -> None:
        self.timesteps += int(steps)

    @property
    def success_rate(self) -> float:
        """Success rate over the window (0 before any episode)."""
        return float(np.mean(self.recent)) if self.recent else 0.0

    @property
    def mastered(self) -> bool:
        """The level's own test: a full window at the required rate, with enough successes."""
        return (
            len(self.recent) == self.rule.window
            and self.success_rate >= self.rule.success_rate
            and self.successes >= self.rule.min_successes
        )

    @property
    def budget_spent(self) -> bool:
        return self.timesteps >= self.rule.max_timesteps

    @property
    def done(self) -> bool:
        return self.mastered or self.budget_spent

    def state(self) -> dict[str, Any]:
        """What a checkpoint stores to resume the level where it stopped."""
        return {
            "recent": list(self.recent),
            "episodes": self.episodes,
            "successes": self.successes,
            "timesteps": self.timesteps,
        }

    def load_state(self, state: dict[str, Any]) -> None:
        self.recent = deque((bool(x) for x in state["recent"]), maxlen=self.rule.window)
        self.episodes = int(state["episodes"])
        self.successes = int(state["successes"])
        self.timesteps = int(state["timesteps"])
