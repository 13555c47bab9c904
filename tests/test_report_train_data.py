"""The data behind the learning curves: merged attempts, curriculum levels, bands over seeds."""

from __future__ import annotations

import numpy as np
import pytest

from herdctl.report.train_data import (
    CURVE_METRICS,
    curve_band,
    group_key,
    learning_curve,
    level_spans,
    mean_level_starts,
    merge_attempts,
    resample,
)


def _records(steps: list[int], level: int = 1, **values: object) -> list[dict[str, object]]:
    return [{"agent_steps": s, "level": level, "level_name": f"L{level}", **values} for s in steps]


def test_a_resume_supersedes_the_updates_after_its_checkpoint() -> None:
    first = _records([100, 200, 300, 400], tag="first")
    second = _records([300, 400, 500], tag="second")  # resumed from the checkpoint at 250
    merged, dropped = merge_attempts([first, second, []])
    assert [r["agent_steps"] for r in merged] == [100, 200, 300, 400, 500]
    assert [r["tag"] for r in merged] == ["first", "first", "second", "second", "second"]
    assert dropped == 2


def test_level_spans_follow_the_levels_in_order() -> None:
    steps = np.array([10.0, 20, 30, 40, 50])
    spans = level_spans(steps, [1, 1, 2, 2, 3], ["a", "a", "b", "b", "c"])
    assert [(s.level, s.name, s.start_step, s.end_step, s.updates) for s in spans] == [
        (1, "a", 10.0, 20.0, 2),
        (2, "b", 30.0, 40.0, 2),
        (3, "c", 50.0, 50.0, 1),
    ]


def test_learning_curve_has_every_panel_and_nan_for_nulls() -> None:
    records = _records([1, 2, 3], effectiveness=None, success_rate=0.5)
    records[1]["effectiveness"] = 40.0
    records.append({"level": 1})  # no agent_steps: skipped
    curve = learning_curve("run", records)
    assert set(curve.values) == set(CURVE_METRICS) and curve.steps.tolist() == [1.0, 2.0, 3.0]
    eff = curve.values["effectiveness"]
    assert np.isnan(eff[0]) and eff[1] == 40.0 and np.isnan(eff[2])
    assert np.isnan(curve.values["reward/centroid"]).all()  # never logged


def test_resample_interpolates_inside_and_never_extrapolates() -> None:
    out = resample(
        np.array([10.0, 20.0, 30.0]), np.array([0.0, np.nan, 2.0]), np.array([0.0, 10, 20, 30, 40])
    )
    assert np.isnan(out[0]) and np.isnan(out[-1])
    assert out[1:4].tolist() == [0.0, 1.0, 2.0]  # the NaN sample is skipped, not propagated


def test_band_is_the_mean_and_standard_deviation_of_the_runs() -> None:
    steps = [100, 200, 300]
    a = learning_curve("a", _records(steps, success_rate=0.2))
    b = learning_curve("b", _records(steps, success_rate=0.6))
    c = learning_curve("c", _records([100, 200], success_rate=1.0))  # ended early
    band = curve_band([a, b, c], "success_rate", points=3)
    assert band.steps.tolist() == [100.0, 200.0, 300.0]
    assert band.count.tolist() == [3, 3, 2]
    assert band.mean[0] == pytest.approx(0.6) and band.std[0] == pytest.approx(np.std([0.2, 0.6, 1.0]))
    assert band.mean[2] == pytest.approx(0.4)  # only the runs that got there


def test_level_starts_are_averaged_over_runs() -> None:
    a = learning_curve("a", _records([10, 20], 1) + _records([30, 40], 2))
    b = learning_curve("b", _records([10], 1) + _records([50], 2) + _records([60], 3))
    assert mean_level_starts([a, b]) == [(1, "L1", 10.0), (2, "L2", 40.0), (3, "L3", 60.0)]


def test_runs_that_differ_only_in_seed_form_one_group() -> None:
    assert group_key(["algo.lr=1e-4", "seed=1"]) == group_key(["seed=2", "algo.lr=1e-4"]) == "algo.lr=1e-4"
    assert group_key(["+seed=3"]) == "(defaults)"
    assert group_key(["algo.lr=1e-3", "seed=1"]) != group_key(["algo.lr=1e-4", "seed=1"])
