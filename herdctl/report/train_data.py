"""The data behind the learning-curve figure: per-update metrics over agent-steps, curriculum levels, bands.

A training run logs one ``/train/metrics`` message per PPO update (flattened here with
:func:`herdctl.tracking.flatten_metrics`): ``level`` (1-based), ``level_name``, ``agent_steps``,
``success_rate``, ``effectiveness`` (null in updates where no episode ended), ``reward/<term>`` and
``loss/<name>``. A resumed run writes ``train-<n>.mcap`` for attempt ``n``; it restarts from its last
checkpoint, so the updates of the earlier attempt past that point never reached the final policy and are
dropped (:func:`merge_attempts`).

A run with ``train.eval`` on also logs ``/train/eval`` (:mod:`herdctl.train.periodic_eval`): at a rollout
boundary every ``train.eval.every`` agent-steps, the mean final effectiveness of the current actor on the same
dev-split scenarios, with the run's wall seconds; :func:`time_to_quality` turns those into the time-to-quality
curve (attempts merged as the updates are).

All functions here are pure: lists of dicts and arrays in, arrays and tuples out.
"""

from __future__ import annotations

import re
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np

from herdctl.env.reward_model import TERM_NAMES

# The reward terms training logs, in the environment's order.
REWARD_TERMS: tuple[str, ...] = TERM_NAMES
# The panels of the learning-curve figure, in order: name -> (title, y-axis label with its unit). The names
# are /train/metrics keys, but for the derived ``collision_rate`` (:func:`learning_curve`) and ``entropy``
# (SB3 logs its negative, ``loss/entropy_loss``).
CURVE_PANELS: dict[str, tuple[str, str]] = {
    "episode_return": ("episode return", "return per drone (reward units)"),
    "success_rate": ("success rate (the level's promotion test)", "episodes (%)"),
    "effectiveness": ("final effectiveness (winding number)", "cows enclosed (%)"),
    "collision_rate": ("episodes ended by a collision", "episodes (%)"),
    "episode_seconds": ("episode length (ended episodes)", "s"),
    "loss/value_loss": ("value loss (critic)", "mean squared error (return units²)"),
    "entropy": ("policy entropy", "nats per action"),
    "loss/approx_kl": ("approx. KL per update", "nats"),
    "loss/explained_variance": ("explained variance (critic)", "fraction (1: perfect)"),
}
# Every series the learning-curve figure draws: the panels, then the reward terms (mean per agent-step,
# unweighted), drawn together in one panel.
CURVE_METRICS: tuple[str, ...] = (*CURVE_PANELS, *(f"reward/{term}" for term in REWARD_TERMS))
# The smoothing of the learning curves: the mean of the last SMOOTH_FRACTION of a run's logged updates
# (at least 1, at most SMOOTH_MAX updates).
SMOOTH_FRACTION = 0.05
SMOOTH_MAX = 50
BAND_POINTS = 200
_SEED_OVERRIDE = re.compile(r"^\+{0,2}seed=")


def merge_attempts(attempts: Sequence[Sequence[Mapping[str, Any]]]) -> tuple[list[dict[str, Any]], int]:
    """The records of a run's attempts (in attempt order) as one history, and how many were dropped.

    Attempt ``k + 1`` resumed from a checkpoint taken at or before its first record's ``agent_steps``; the
    records of earlier attempts from that step on are superseded and dropped.
    """
    merged: list[dict[str, Any]] = []
    dropped = 0
    for records in attempts:
        if not records:
            continue
        start = _steps(records[0])
        kept = [r for r in merged if _steps(r) < start]
        dropped += len(merged) - len(kept)
        merged = kept + [dict(r) for r in records]
    return merged, dropped


def _steps(record: Mapping[str, Any]) -> float:
    value = record.get("agent_steps")
    return float(value) if isinstance(value, (int, float)) and not isinstance(value, bool) else float("nan")


class LevelSpan(NamedTuple):
    """The updates a run spent at one curriculum level.

    :param level: 1-based level number.
    :param name: e.g. ``formation-1``.
    :param start_step: agent-steps at the level's first update.
    :param end_step: agent-steps at its last update.
    :param updates: number of updates logged at the level.
    """

    level: int
    name: str
    start_step: float
    end_step: float
    updates: int


@dataclass(frozen=True)
class LearningCurve:
    """One run's metrics over training.

    :param run: the run's name.
    :param steps: ``(N,)`` agent-steps of each logged update.
    :param values: metric name -> ``(N,)`` values, NaN where the update logged none (``null``).
    :param levels: the levels in the order the run went through them.
    """

    run: str
    steps: np.ndarray
    values: Mapping[str, np.ndarray]
    levels: tuple[LevelSpan, ...]


def level_spans(steps: np.ndarray, levels: Sequence[Any], names: Sequence[Any]) -> tuple[LevelSpan, ...]:
    """Consecutive updates at the same level as :class:`LevelSpan` (a level re-entered counts twice)."""
    spans: list[LevelSpan] = []
    start = 0
    for i in range(1, len(levels) + 1):
        if i == len(levels) or levels[i] != levels[start]:
            level = levels[start]
            spans.append(
                LevelSpan(
                    int(level) if level is not None else 0,
                    str(names[start]) if names[start] is not None else f"level-{level}",
                    float(steps[start]),
                    float(steps[i - 1]),
                    i - start,
                )
            )
            start = i
    return tuple(spans)


def learning_curve(
    run: str, records: Sequence[Mapping[str, Any]], metrics: Sequence[str] = CURVE_METRICS
) -> LearningCurve:
    """The :class:`LearningCurve` of flat ``/train/metrics`` records; records without ``agent_steps`` are
    skipped, and metrics a record lacks (or logged as null) are NaN.

    Two metrics are derived: ``collision_rate``, 100 x ``collisions`` / ``episodes`` of the update's window
    (NaN where no episode ended), and ``entropy``, ``-loss/entropy_loss``.
    """
    usable = [r for r in records if np.isfinite(_steps(r))]
    steps = np.array([_steps(r) for r in usable], dtype=float)
    values = {name: np.array([record_metric(r, name) for r in usable], dtype=float) for name in metrics}
    spans = level_spans(steps, [r.get("level") for r in usable], [r.get("level_name") for r in usable])
    return LearningCurve(run, steps, values, spans)


def record_metric(record: Mapping[str, Any], name: str) -> float:
    """One flat ``/train/metrics`` record's value of ``name``, the derived ``collision_rate`` and ``entropy``
    included (:func:`learning_curve`); NaN where the record lacks it or logged it as null."""
    if name == "collision_rate":
        episodes = _number(record.get("episodes"))
        return 100.0 * _number(record.get("collisions")) / episodes if episodes > 0 else float("nan")
    if name == "entropy":
        return -_number(record.get("loss/entropy_loss"))
    return _number(record.get(name))


def smoothed(curve: LearningCurve, window: int) -> LearningCurve:
    """``curve`` with every metric replaced by its :func:`smooth` over ``window`` updates."""
    values = {name: smooth(v, window) for name, v in curve.values.items()}
    return LearningCurve(curve.run, curve.steps, values, curve.levels)


def smoothing_window(updates: int) -> int:
    """How many logged updates the learning curves average: :data:`SMOOTH_FRACTION` of ``updates``, at
    least 1 and at most :data:`SMOOTH_MAX`."""
    return int(min(SMOOTH_MAX, max(1, round(SMOOTH_FRACTION * updates))))


def smooth(values: np.ndarray, window: int) -> np.ndarray:
    """The trailing mean of the last ``window`` finite values at each point (NaN values skipped; NaN where
    the window holds none).

    :param values: ``(N,)``.
    :param window: >= 1 points.
    :return: ``(N,)``.
    """
    if window < 1:
        raise ValueError(f"window={window} is out of range: allowed >= 1")
    finite = np.isfinite(values)
    total = np.concatenate([[0.0], np.cumsum(np.where(finite, values, 0.0))])
    count = np.concatenate([[0], np.cumsum(finite)])
    n = np.arange(1, values.size + 1)
    lo = np.maximum(n - window, 0)
    held = count[n] - count[lo]
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(held > 0, (total[n] - total[lo]) / held, np.nan)


def _number(value: Any) -> float:
    if isinstance(value, bool):
        return float(value)
    if isinstance(value, (int, float)):
        return float(value)
    return float("nan")


class CurveBand(NamedTuple):
    """Mean and spread of one metric over several runs on a common agent-steps grid.

    :param metric: the metric name.
    :param steps: ``(G,)`` the grid.
    :param mean: ``(G,)`` mean over the runs that cover each grid point (NaN where none does).
    :param std: ``(G,)`` their standard deviation (ddof 0).
    :param count: ``(G,)`` how many runs cover each grid point.
    """

    metric: str
    steps: np.ndarray
    mean: np.ndarray
    std: np.ndarray
    count: np.ndarray


def resample(steps: np.ndarray, values: np.ndarray, grid: np.ndarray) -> np.ndarray:
    """``values`` at ``steps`` linearly interpolated onto ``grid`` between its first and last finite
    value; NaN outside that range (a run is never extrapolated)."""
    finite = np.isfinite(values) & np.isfinite(steps)
    out = np.full(grid.shape, np.nan)
    if not finite.any():
        return out
    x, y = steps[finite], values[finite]
    order = np.argsort(x, kind="stable")
    x, y = x[order], y[order]
    inside = (grid >= x[0]) & (grid <= x[-1])
    out[inside] = np.interp(grid[inside], x, y)
    return out


def curve_band(curves: Sequence[LearningCurve], metric: str, points: int = BAND_POINTS) -> CurveBand:
    """The band of ``metric`` over ``curves``: each run resampled onto ``points`` steps spanning all runs."""
    starts = [c.steps.min() for c in curves if c.steps.size]
    ends = [c.steps.max() for c in curves if c.steps.size]
    if not starts:
        empty = np.zeros(0)
        return CurveBand(metric, empty, empty, empty, np.zeros(0, dtype=int))
    grid = np.linspace(min(starts), max(ends), points)
    stack = np.array([resample(c.steps, c.values[metric], grid) for c in curves])
    count = np.isfinite(stack).sum(0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # grid points no run covers: NaN, as documented
        mean = np.nanmean(stack, axis=0)
        std = np.nanstd(stack, axis=0)
    return CurveBand(metric, grid, mean, std, count)


def mean_level_starts(curves: Sequence[LearningCurve]) -> list[tuple[int, str, float]]:
    """Per level reached by any run: (level, name, mean agent-steps at which the runs first entered it)."""
    starts: dict[int, tuple[str, list[float]]] = {}
    for curve in curves:
        seen: set[int] = set()
        for span in curve.levels:
            if span.level in seen:
                continue
            seen.add(span.level)
            starts.setdefault(span.level, (span.name, []))[1].append(span.start_step)
    return [(level, name, float(np.mean(s))) for level, (name, s) in sorted(starts.items())]


def group_key(overrides: Sequence[str]) -> str:
    """Runs that differ only in their seed form one group: their overrides without ``seed=...``, sorted."""
    kept = sorted(o for o in overrides if not _SEED_OVERRIDE.match(o))
    return " ".join(kept) if kept else "(defaults)"


def last_finite(values: np.ndarray) -> float | None:
    """The last finite value of a series, or ``None``."""
    finite = values[np.isfinite(values)]
    return float(finite[-1]) if finite.size else None


class CurveGroup(NamedTuple):
    """Runs drawn as one line: one run, or the seeds of a configuration as a mean and a band.

    :param name: the group's name (the run, or the overrides the seeds share).
    :param curves: its runs' curves.
    :param bands: metric -> band of the smoothed curves (only when the group has several runs).
    :param window: the smoothing window, logged updates (:func:`smoothing_window`).
    """

    name: str
    curves: Sequence[LearningCurve]
    bands: Mapping[str, CurveBand]
    window: int = 1


class TimeToQuality(NamedTuple):
    """One run's periodic evaluations (``/train/eval``): quality against agent-steps and wall time.

    :param run: the run's name.
    :param drone_count: the drone count of ``score`` (the run's ``train.eval.best_at``, 8 by default).
    :param steps: ``(K,)`` agent-steps of each evaluation.
    :param wall_s: ``(K,)`` training wall seconds at each (summed over attempts, evaluations included).
    :param evals_wall_s: ``(K,)`` of those, the seconds spent in earlier evaluations.
    :param score: ``(K,)`` the run's score (%) at ``drone_count``: what ``best.zip`` keeps the best of.
    :param collisions: ``(K,)`` collision-ended episodes at ``drone_count``.
    :param episodes: episodes per drone count; ``seed``, ``split``, ``shield``: what they were.
    :param score_name: which score (:data:`herdctl.tracking.formats.EVAL_SCORES`): ``effectiveness`` (logs of
        revisions before the name was logged too), or ``goal_fraction`` with ``task=drive``.
    """

    run: str
    drone_count: int
    steps: np.ndarray
    wall_s: np.ndarray
    evals_wall_s: np.ndarray
    score: np.ndarray
    collisions: np.ndarray
    episodes: int
    seed: int
    split: str
    shield: str
    score_name: str = "effectiveness"

    @property
    def best(self) -> int | None:
        """Index of the best evaluation (the first of equals, as ``best.zip`` keeps it), or ``None``."""
        finite = np.isfinite(self.score)
        if not finite.any():
            return None
        return int(np.argmax(np.where(finite, self.score, -np.inf)))

    def first_reaching(self, level: float) -> int | None:
        """Index of the first evaluation at or above ``level`` % (``None``: never reached)."""
        hit = np.flatnonzero(self.score >= level)
        return int(hit[0]) if hit.size else None


def time_to_quality(run: str, records: Sequence[Mapping[str, Any]]) -> TimeToQuality | None:
    """The :class:`TimeToQuality` of flat ``/train/eval`` records (``None`` if there are none); the drone
    count is the records' ``best_at``, records without ``agent_steps`` are skipped."""
    usable = [r for r in records if np.isfinite(_steps(r))]
    if not usable:
        return None
    first = usable[0]
    count = int(first.get("best_at", 8))
    name = str(first.get("score_name", "effectiveness"))
    return TimeToQuality(
        run,
        count,
        np.array([_steps(r) for r in usable], dtype=float),
        np.array([_number(r.get("wall_s")) for r in usable], dtype=float),
        np.array([_number(r.get("evals_wall_s", 0.0)) for r in usable], dtype=float),
        np.array([_number(r.get(f"drones_{count}/{name}")) for r in usable], dtype=float),
        np.array([_number(r.get(f"drones_{count}/collisions")) for r in usable], dtype=float),
        int(first.get("episodes", 0)),
        int(first.get("seed", -1)),
        str(first.get("split", "dev")),
        str(first.get("shield", "-")),
        name,
    )
