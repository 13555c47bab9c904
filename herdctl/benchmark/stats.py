"""Statistics of a benchmark's cells as the field does them: point estimates with bootstrap intervals.

A *cell* is one controller, one condition and one drone count. Its scores form a matrix ``(runs, episodes)``
of final effectiveness (%): one row per training seed of a learned setup (one row for a rule-based
baseline, which has no training seed), one column per scenario, the same scenarios for every controller.

Intervals come from ``rliable`` (Agarwal et al., 2021, "Deep RL at the edge of the statistical precipice"):
for a learned setup, the stratified bootstrap over training seeds, which resamples the seeds independently
for every scenario, so the interval says how much the mean would move with other seeds on these scenarios;
for a baseline, which a seed does not change, the bootstrap over scenarios (the only variation there is).
The mean and the interquartile mean (IQM, rliable's recommended robust aggregate) are both reported.
"""

from __future__ import annotations

import contextlib
import warnings
from collections.abc import Sequence
from dataclasses import asdict, dataclass

import numpy as np

CONFIDENCE = 0.95
BOOTSTRAP_REPS = 2000  # resamples per interval: the bounds move by < 0.2 points at 3 x 100 scores
BOOTSTRAP_SEED = 0  # intervals are reproducible: the same scores give the same bounds


@dataclass(frozen=True)
class Interval:
    """A point estimate with its 95 % bootstrap interval."""

    value: float
    low: float
    high: float

    def as_dict(self) -> dict[str, float]:
        return asdict(self)


@contextlib.contextmanager
def _quiet_absl():
    """rliable logs a line per estimate through absl; a table of 100 cells does not need 100 lines."""
    from absl import logging as absl_logging

    level = absl_logging.get_verbosity()
    absl_logging.set_verbosity(absl_logging.WARNING)
    try:
        yield
    finally:
        absl_logging.set_verbosity(level)


@contextlib.contextmanager
def _seeded_global_numpy(seed: int):
    """rliable 1.2's StratifiedBootstrap draws its resamples from NumPy's global generator (its
    ``random_state`` argument is not used for them), so the global state is seeded for the call and put
    back after it: the same scores give the same interval, and nobody else's random stream moves."""
    state = np.random.get_state()  # noqa: NPY002 (rliable's own generator, see above)
    np.random.seed(seed)  # noqa: NPY002
    try:
        yield
    finally:
        np.random.set_state(state)  # noqa: NPY002


def aggregate_iqm(scores: np.ndarray) -> float:
    """The interquartile mean of every score: rliable's ``aggregate_iqm`` (scipy's ``trim_mean`` cutting a
    quarter from each end of the flattened scores), the same NumPy operations so the same bits, without
    scipy's per-call argument handling, which took about 1 ms a call here, and an interval calls it 2,000
    times (a quarter of a benchmark's results writing)."""
    flat = np.asarray(scores, dtype=float).ravel()
    if flat.size == 0 or np.isnan(flat).any():  # as scipy's default nan_policy ("propagate") gives
        return float("nan")
    low = int(0.25 * flat.size)
    high = flat.size - low
    return np.mean(np.partition(flat, (low, high - 1))[low:high])


def _estimate(scores: np.ndarray, metric: str, over: str) -> Interval:
    from rliable import library as rly
    from rliable import metrics

    funcs = {"mean": metrics.aggregate_mean, "iqm": aggregate_iqm}
    func = funcs[metric]
    matrix = np.asarray(scores, dtype=float)
    if over == "scenarios":  # one run: resample the scenarios, each a "run" of one task
        matrix = matrix.reshape(-1, 1)
    if matrix.shape[0] < 2:  # nothing to resample
        value = float(func(matrix))
        return Interval(value, value, value)
    with warnings.catch_warnings(), _quiet_absl(), _seeded_global_numpy(BOOTSTRAP_SEED):
        # rliable passes a RandomState to arch, which warns that it prefers a Generator.
        warnings.filterwarnings("ignore", category=FutureWarning)
        point, interval = rly.get_interval_estimates(
            {"x": matrix},
            lambda s: np.array([func(s)]),
            reps=BOOTSTRAP_REPS,
            confidence_interval_size=CONFIDENCE,
        )
    return Interval(float(point["x"][0]), float(interval["x"][0, 0]), float(interval["x"][1, 0]))


def interval(scores: np.ndarray, metric: str = "mean") -> tuple[Interval, str]:
    """The ``metric`` ("mean" or "iqm") of a ``(runs, episodes)`` score matrix with its interval, and what
    the interval is over ("training seeds" for several runs, "scenarios" for one)."""
    matrix = np.atleast_2d(np.asarray(scores, dtype=float))
    if matrix.ndim != 2 or matrix.size == 0:
        raise ValueError(f"scores must be a non-empty (runs, episodes) matrix, got shape {matrix.shape}")
    over = "training seeds" if matrix.shape[0] > 1 else "scenarios"
    return _estimate(matrix, metric, "seeds" if matrix.shape[0] > 1 else "scenarios"), over


@dataclass(frozen=True)
class CellStats:
    """Everything a table shows for one cell, over all its runs and episodes."""

    runs: int  # training seeds (1 for a baseline)
    episodes: int  # scenarios per run
    effectiveness: Interval  # mean final effectiveness, %
    iqm: Interval  # interquartile mean of final effectiveness, %
    interval_over: str  # "training seeds" or "scenarios"
    median: float  # median final effectiveness over every episode, %
    per_run_mean: tuple[float, ...]  # each run's mean (seed to seed spread), %
    collisions: int  # collision-ended episodes, over every run
    collisions_per_run: float  # ... per run (out of `episodes`)
    unsafe_drone_episodes: int  # episodes with two drones nearer than the collision distance
    unsafe_cow_episodes: int  # episodes with a drone nearer to a cow than eval.min_cow_distance
    first_nonzero_s: float | None  # mean time of the first non-zero score, s (episodes that had one)
    peak_s: float | None  # mean time of the peak score, s
    first_nonzero_step: float | None  # the same in control steps (paper Figure 4)
    peak_step: float | None

    def as_dict(self) -> dict:
        data = asdict(self)
        data["effectiveness"] = self.effectiveness.as_dict()
        data["iqm"] = self.iqm.as_dict()
        data["per_run_mean"] = list(self.per_run_mean)
        return data


def _mean_or_none(values: Sequence[float]) -> float | None:
    return float(np.mean(values)) if len(values) else None


def cell_stats(runs: Sequence[Sequence[dict]], dt: float) -> CellStats:
    """Statistics of a cell from its episode rows (``episodes.csv`` rows, one list per run).

    :param runs: for each run (training seed), its episodes' rows; every run the same scenarios.
    :param dt: seconds per control step.
    """
    if not runs or not all(runs):
        raise ValueError("a cell needs at least one run with at least one episode")
    episodes = {len(r) for r in runs}
    if len(episodes) != 1:
        raise ValueError(f"runs of one cell played different numbers of episodes: {sorted(episodes)}")
    order = [sorted(r, key=lambda row: int(row["episode"])) for r in runs]
    ids = [[int(row["episode"]) for row in r] for r in order]
    if any(i != ids[0] for i in ids):
        raise ValueError("runs of one cell played different scenarios: results would not pair up")
    scores = np.array([[float(row["final_effectiveness"]) for row in r] for r in order])
    every = [row for r in order for row in r]
    effectiveness, over = interval(scores, "mean")
    iqm, _ = interval(scores, "iqm")
    first = [int(row["first_nonzero_step"]) for row in every if int(row["first_nonzero_step"]) >= 0]
    peak = [int(row["peak_step"]) for row in every if int(row["peak_step"]) >= 0]
    collided = sum(_truthy(row["collided"]) for row in every)
    first_step, peak_step = _mean_or_none(first), _mean_or_none(peak)
    return CellStats(
        runs=len(order),
        episodes=scores.shape[1],
        effectiveness=effectiveness,
        iqm=iqm,
        interval_over=over,
        median=float(np.median(scores)),
        per_run_mean=tuple(float(m) for m in scores.mean(axis=1)),
        collisions=int(collided),
        collisions_per_run=collided / len(order),
        unsafe_drone_episodes=sum(int(row["unsafe_drone_steps"]) > 0 for row in every),
        unsafe_cow_episodes=sum(int(row["unsafe_cow_steps"]) > 0 for row in every),
        first_nonzero_s=None if first_step is None else first_step * dt,
        peak_s=None if peak_step is None else peak_step * dt,
        first_nonzero_step=first_step,
        peak_step=peak_step,
    )


def _truthy(value: object) -> bool:
    """A CSV cell's boolean (``True``/``False`` as csv writes Python's bools)."""
    if isinstance(value, bool):
        return value
    return str(value).strip().lower() in ("true", "1", "yes")


@dataclass(frozen=True)
class ScenarioGap:
    """One scenario where a learned setup and the reference baseline differ."""

    episode: int  # the scenario id (the ``episode`` column of ``episodes.csv``)
    learned: float  # the learned setup's final effectiveness there, mean over training seeds, %
    reference: float  # the baseline's final effectiveness there, %
    collided: int  # training seeds whose episode there ended in a collision


@dataclass(frozen=True)
class PairedGap:
    """A learned setup against a baseline on the same scenarios: where it is behind, by how much, and where.

    The difference is per scenario (the learned score minus the baseline's on that scenario), so the two are
    compared on equal ground; its interval is the stratified bootstrap over training seeds, as the cells'
    are, since the baseline's score on a scenario does not move with a seed.
    """

    difference: Interval  # mean over scenarios of learned - reference, points
    behind: int  # scenarios where the learned mean over seeds is below the baseline's score
    level: int  # ... equal to it
    ahead: int  # ... above it
    behind_collided: int  # learned episodes (seed x scenario) ending in a collision, in the behind scenarios
    behind_episodes: int  # learned episodes (seed x scenario) in the behind scenarios
    worst: tuple[ScenarioGap, ...]  # the scenarios with the largest shortfall, largest first

    def as_dict(self) -> dict:
        data = asdict(self)
        data["difference"] = self.difference.as_dict()
        data["worst"] = [asdict(w) for w in self.worst]
        return data


def paired_gap(
    learned: Sequence[Sequence[dict]], reference: Sequence[dict], worst: int = 3, tie: float = 1e-9
) -> PairedGap:
    """A learned cell against a baseline's cell of the same condition and drone count.

    :param learned: the learned setup's episode rows, one list per training seed.
    :param reference: the baseline's episode rows (one run).
    :param worst: how many of the largest shortfalls to name.
    :param tie: scores nearer than this count as level.
    """
    if not learned or not all(learned) or not reference:
        raise ValueError("a paired comparison needs episodes on both sides")
    order = [sorted(r, key=lambda row: int(row["episode"])) for r in learned]
    base = sorted(reference, key=lambda row: int(row["episode"]))
    ids = [int(row["episode"]) for row in base]
    if any([int(row["episode"]) for row in r] != ids for r in order):
        raise ValueError("the learned setup and the baseline played different scenarios: they do not pair up")
    scores = np.array([[float(row["final_effectiveness"]) for row in r] for r in order])
    ref = np.array([float(row["final_effectiveness"]) for row in base])
    collided = np.array([[_truthy(row["collided"]) for row in r] for r in order])
    difference, _ = interval(scores - ref[None, :], "mean")
    gap = scores.mean(axis=0) - ref
    behind = gap < -tie
    named = [j for j in np.argsort(gap, kind="stable") if behind[j]][:worst]
    return PairedGap(
        difference=difference,
        behind=int(behind.sum()),
        level=int((np.abs(gap) <= tie).sum()),
        ahead=int((gap > tie).sum()),
        behind_collided=int(collided[:, behind].sum()),
        behind_episodes=int(behind.sum()) * len(order),
        worst=tuple(
            ScenarioGap(ids[j], float(scores[:, j].mean()), float(ref[j]), int(collided[:, j].sum()))
            for j in named
        ),
    )
