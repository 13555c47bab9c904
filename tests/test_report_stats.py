"""Box-plot summaries and the seeded percentile bootstrap."""

from __future__ import annotations

import numpy as np
import pytest

from herdctl.report.stats import bootstrap_mean_ci, box_stats


def test_box_stats_match_numpy_and_skip_nan() -> None:
    values = np.array([0.0, 12.5, 50.0, 75.0, 100.0, np.nan])
    s = box_stats(values)
    finite = values[:-1]
    assert s.n == 5 and s.mean == pytest.approx(finite.mean())
    assert (s.q1, s.median, s.q3) == tuple(np.percentile(finite, [25, 50, 75]))
    assert (s.low, s.high) == (0.0, 100.0)
    assert box_stats(np.array([np.nan])).n == 0


def test_bootstrap_is_reproducible_with_a_seed_and_brackets_the_mean() -> None:
    values = np.random.default_rng(1).normal(3.0, 2.0, 200)
    a = bootstrap_mean_ci(values, rng=np.random.default_rng(7))
    b = bootstrap_mean_ci(values, rng=np.random.default_rng(7))
    c = bootstrap_mean_ci(values, rng=np.random.default_rng(8))
    assert a == b and a != c
    assert a.low < a.mean < a.high and a.mean == pytest.approx(values.mean())
    # the percentile interval of a mean of 200 normal values is close to mean +- 1.96 sd / sqrt(n)
    half = 1.96 * values.std(ddof=1) / np.sqrt(values.size)
    assert (a.high - a.low) / 2 == pytest.approx(half, rel=0.15)


def test_bootstrap_of_a_constant_has_no_width_and_narrows_with_more_data() -> None:
    flat = bootstrap_mean_ci(np.full(10, 4.0))
    assert (flat.low, flat.mean, flat.high) == (4.0, 4.0, 4.0)
    rng = np.random.default_rng(0)
    small = bootstrap_mean_ci(rng.normal(0, 1, 20))
    large = bootstrap_mean_ci(rng.normal(0, 1, 2000))
    assert large.high - large.low < (small.high - small.low) / 4


def test_bootstrap_refuses_bad_input() -> None:
    with pytest.raises(ValueError, match="at least one value"):
        bootstrap_mean_ci(np.zeros(0))
    with pytest.raises(ValueError, match="must be finite"):
        bootstrap_mean_ci(np.array([1.0, np.nan]))
    with pytest.raises(ValueError, match="confidence=1.5 is out of range"):
        bootstrap_mean_ci(np.ones(3), confidence=1.5)
    with pytest.raises(ValueError, match="resamples=0 is out of range"):
        bootstrap_mean_ci(np.ones(3), resamples=0)
