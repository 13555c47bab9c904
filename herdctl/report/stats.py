"""Small statistics for the report: box-plot summaries and a seeded percentile bootstrap of a mean."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

BOOTSTRAP_RESAMPLES = 10_000
CONFIDENCE = 0.95
_CHUNK = 1_000  # resamples drawn at a time, so 1,000 pairs x 10,000 resamples stays small in memory


class BoxStats(NamedTuple):
    """Summary statistics of one box (the paper's Figure 3 shows mean, median and quartiles).

    :param n: number of values.
    :param mean: their mean.
    :param median: their median.
    :param q1: 25th percentile (linear interpolation, as NumPy's default).
    :param q3: 75th percentile.
    :param low: smallest value.
    :param high: largest value.
    """

    n: int
    mean: float
    median: float
    q1: float
    q3: float
    low: float
    high: float


def box_stats(values: np.ndarray) -> BoxStats:
    """:class:`BoxStats` of the finite values (all NaN when there are none)."""
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    if v.size == 0:
        nan = float("nan")
        return BoxStats(0, nan, nan, nan, nan, nan, nan)
    q1, median, q3 = np.percentile(v, [25, 50, 75])
    return BoxStats(
        int(v.size), float(v.mean()), float(median), float(q1), float(q3), float(v.min()), float(v.max())
    )


class ConfidenceInterval(NamedTuple):
    """A mean with its bootstrap confidence interval.

    :param n: number of values.
    :param mean: their mean.
    :param low: lower bound.
    :param high: upper bound.
    :param confidence: e.g. 0.95.
    """

    n: int
    mean: float
    low: float
    high: float
    confidence: float


def bootstrap_mean_ci(
    values: np.ndarray,
    *,
    resamples: int = BOOTSTRAP_RESAMPLES,
    confidence: float = CONFIDENCE,
    rng: np.random.Generator | None = None,
) -> ConfidenceInterval:
    """Percentile bootstrap interval of the mean: ``resamples`` means of ``n`` values drawn with replacement.

    :param values: ``(n,)`` finite values, ``n >= 1``.
    :param resamples: number of bootstrap resamples, >= 1.
    :param confidence: in (0, 1).
    :param rng: the generator to draw from (seed it for a reproducible interval); default seed 0.
    :raises ValueError: no values, non-finite values, or an argument out of range.
    """
    v = np.asarray(values, dtype=float)
    if v.ndim != 1 or v.size == 0:
        raise ValueError(f"bootstrap needs a 1-d array of at least one value, got shape {v.shape}")
    if not np.isfinite(v).all():
        raise ValueError("bootstrap values must be finite: drop NaN and infinite values first")
    if not (isinstance(resamples, int) and resamples >= 1):
        raise ValueError(f"resamples={resamples!r} is out of range: allowed an integer >= 1")
    if not 0.0 < confidence < 1.0:
        raise ValueError(f"confidence={confidence!r} is out of range: allowed 0 < confidence < 1")
    rng = rng if rng is not None else np.random.default_rng(0)
    n = v.size
    means = np.empty(resamples)
    for start in range(0, resamples, _CHUNK):
        stop = min(start + _CHUNK, resamples)
        picks = rng.integers(0, n, size=(stop - start, n))
        means[start:stop] = v[picks].mean(axis=1)
    alpha = (1.0 - confidence) / 2.0
    low, high = np.quantile(means, [alpha, 1.0 - alpha])
    return ConfidenceInterval(n, float(v.mean()), float(low), float(high), confidence)
