"""The data behind the evaluation figures, from folders herdctl eval wrote (the session's learned, level-2
and CBF evaluations), checked against episodes.csv read independently with csv."""

from __future__ import annotations

import csv
import dataclasses
from pathlib import Path

import numpy as np
import pytest

from herdctl.protocol.episodes import summarise
from herdctl.report import episode_data as ep
from herdctl.report import eval_data as ev
from herdctl.report.errors import ReportInputError
from herdctl.report.eval_folder import EvalSource, load_eval_source
from herdctl.report.table import table_from_rows
from herdctl.tracking.formats import EPISODE_COLUMNS

COUNTS = (4, 8)  # conftest.TINY_EVAL's
EPISODES = 4


@pytest.fixture(scope="module")
def folders(tiny_evals: dict[str, Path]) -> list[Path]:
    """The learned controller, CBF, and the learned controller again from another checkpoint."""
    return [tiny_evals["rl"], tiny_evals["cbf"], tiny_evals["rl-level2"]]


@pytest.fixture(scope="module")
def sources(folders: list[Path]) -> list[EvalSource]:
    return [load_eval_source(f) for f in folders]


def _csv(folder: Path) -> list[dict[str, str]]:
    with open(folder / "episodes.csv", newline="") as fh:
        return list(csv.DictReader(fh))


def _combined(sources: list[EvalSource]) -> tuple[list[ev.Label], ev.EpisodeTable]:
    labels = ev.source_labels(sources)
    return labels, ev.combined_table(sources, labels)


def test_labels_tell_apart_one_controller_in_several_folders(sources: list[EvalSource]) -> None:
    labels = ev.source_labels(sources)
    assert [lab.label for lab in labels] == ["rl [rl]", "cbf", "rl [rl-level2]"]
    assert [lab.source for lab in labels] == [0, 1, 2]


def test_figure3_has_one_box_per_controller_and_drone_count_with_the_csv_values(
    sources: list[EvalSource], folders: list[Path]
) -> None:
    labels, table = _combined(sources)
    boxes = ev.effectiveness_boxes(table)
    assert len(boxes) == len(COUNTS) * len(labels)
    assert [b.drone_count for b in boxes[:3]] == [4, 4, 4]  # grouped by drone count, then label
    assert [b.label for b in boxes[:3]] == [lab.label for lab in labels]
    rows = _csv(folders[1])
    for box in (b for b in boxes if b.label == "cbf"):
        expected = [float(r["final_effectiveness"]) for r in rows if int(r["drone_count"]) == box.drone_count]
        assert box.values.tolist() == expected
        assert box.stats.n == EPISODES and box.stats.mean == pytest.approx(np.mean(expected))
        assert box.stats.median == pytest.approx(np.median(expected))


def test_figure4_means_equal_the_evaluation_summary(sources: list[EvalSource], folders: list[Path]) -> None:
    labels, table = _combined(sources)
    timing = ev.timing_means(table)
    assert len(timing) == len(labels) * (len(COUNTS) + 1)  # each count, then all counts pooled
    for label, folder in (("rl [rl]", folders[0]), ("cbf", folders[1])):  # (the tiny policy may score 0)
        raw = _csv(folder)
        typed = table.where(label=label).rows()
        for row in summarise(typed):
            mine = next(t for t in timing if t.label == label and t.drone_count == row["drone_count"])
            assert mine.first_nonzero_mean == pytest.approx(row["first_nonzero_step_mean"], nan_ok=True)
            assert mine.peak_mean == pytest.approx(row["peak_step_mean"], nan_ok=True)
        pooled = next(t for t in timing if t.label == label and t.drone_count is None)
        scored = [int(r["first_nonzero_step"]) for r in raw if int(r["first_nonzero_step"]) >= 0]
        assert pooled.episodes == len(raw) and pooled.scored == len(scored)
        if scored:
            assert pooled.first_nonzero_mean == pytest.approx(np.mean(scored))
    assert any(t.scored for t in timing if t.label == "cbf")  # CBF scores within 6 s


def test_collision_counts_equal_the_csv_and_the_paper_figure_sits_at_8_drones(
    sources: list[EvalSource], folders: list[Path]
) -> None:
    labels, table = _combined(sources)
    rows = ev.collision_counts(table)
    assert len(rows) == len(COUNTS) * len(labels)
    raw = _csv(folders[0])
    for r in (r for r in rows if r.label == "rl [rl]"):
        at = [x for x in raw if int(x["drone_count"]) == r.drone_count]
        assert r.episodes == len(at) and r.collisions == sum(x["collided"] == "True" for x in at)
    assert sum(r.collisions for r in rows if r.label == "cbf") == 0
    assert ev.paper_collisions(8) == "29/100 (RL)" and ev.paper_collisions(4) == "-"


def test_convergence_steps_leave_out_episodes_that_never_converged() -> None:
    rows = [_typed(e, convergence_step=c) for e, c in enumerate([120, -1, 300])]
    table = table_from_rows(rows).with_column("label", ["a"] * 3)
    assert ev.convergence_steps(table)["a"].tolist() == [120.0, 300.0]


def _typed(episode: int, label: str = "a", count: int = 8, **changes: object) -> dict[str, object]:
    row: dict[str, object] = {name: 0 for name in EPISODE_COLUMNS}
    row.update(controller=label, drone_count=count, episode=episode, ending="time_limit", collided=False)
    row.update(changes)
    return row


def test_paired_differences_match_on_drone_count_and_episode_only() -> None:
    a = [_typed(e, "a", k, final_effectiveness=50.0 + e) for k in (4, 8) for e in range(4)]
    b = [
        _typed(e, "b", k, final_effectiveness=40.0) for k in (4, 8) for e in range(1, 5)
    ]  # 0 missing, 4 extra
    rows = a + b
    table = table_from_rows(rows).with_column("label", [r["controller"] for r in rows])
    counts, va, vb = ev.paired_values(table, "a", "b", "final_effectiveness")
    assert counts.tolist() == [4, 4, 4, 8, 8, 8]
    assert va.tolist() == [51.0, 52.0, 53.0] * 2 and vb.tolist() == [40.0] * 6
    diffs = ev.paired_differences(table, [("a", "b")], resamples=500, seed=3)
    assert [d.drone_count for d in diffs] == [4, 8, None]
    pooled = diffs[-1]
    assert pooled.ci.n == 6 and pooled.ci.mean == pytest.approx(12.0)
    assert pooled.ci.low <= 12.0 <= pooled.ci.high
    again = ev.paired_differences(table, [("a", "b")], resamples=500, seed=3)
    assert again == diffs  # seeded


def test_paired_differences_on_the_evaluations_of_one_scenario_set(sources: list[EvalSource]) -> None:
    labels, table = _combined(sources)
    pairs, notes = ev.comparable_pairs(sources, labels)
    assert len(pairs) == 3 and not notes  # same evaluation seed: every pair shares its scenarios
    diffs = ev.paired_differences(table, pairs, resamples=300)
    rl = _csv(sources[0].path)
    cbf = {(r["drone_count"], r["episode"]): float(r["final_effectiveness"]) for r in _csv(sources[1].path)}
    expected = np.mean([float(r["final_effectiveness"]) - cbf[(r["drone_count"], r["episode"])] for r in rl])
    pooled = next(d for d in diffs if (d.a, d.b) == ("rl [rl]", "cbf") and d.drone_count is None)
    assert pooled.ci.n == len(rl) and pooled.ci.mean == pytest.approx(expected)


def test_pairs_with_different_evaluation_seeds_are_not_paired(sources: list[EvalSource]) -> None:
    other = dataclasses.replace(
        sources[1], manifest=dataclasses.replace(sources[1].manifest, extra={"seed": 99})
    )
    mixed = [sources[0], other]
    pairs, notes = ev.comparable_pairs(mixed, ev.source_labels(mixed))
    assert pairs == [] and "seeds 1000 and 99 differ" in notes[0]


def test_comparison_rows_pool_a_controllers_folders_with_their_spread(sources: list[EvalSource]) -> None:
    labels, table = _combined(sources)
    rows = ev.comparison_rows(table, labels)
    assert [r.label for r in rows] == ["rl [rl]", "cbf", "rl [rl-level2]", "rl (2 folders)"]
    means = [np.mean([float(r["final_effectiveness"]) for r in _csv(sources[i].path)]) for i in (0, 2)]
    pooled = rows[-1]
    assert pooled.folders == 2 and pooled.episodes == 2 * len(COUNTS) * EPISODES
    assert pooled.spread == pytest.approx(np.std(means, ddof=1))
    assert pooled.effectiveness.mean == pytest.approx(np.mean(means))
    assert rows[0].spread is None


def test_series_band_is_the_median_over_the_episodes_still_running(sources: list[EvalSource]) -> None:
    group = ep.group_series(sources[0].series, "rl", 8)
    assert [s.episode for s in group] == list(range(EPISODES))
    band = ep.series_band(group, "centroid_distance")
    longest = max(s.series["centroid_distance"].size for s in group)
    assert band.time.size == longest and band.episodes == EPISODES
    stack = np.full((EPISODES, longest), np.nan)
    for i, s in enumerate(group):
        stack[i, : s.series["centroid_distance"].size] = s.series["centroid_distance"]
    k = 5
    assert band.median[k] == pytest.approx(np.nanmedian(stack[:, k]))
    assert band.count[0] == EPISODES and band.count[-1] == np.isfinite(stack[:, -1]).sum()


def test_segments_cover_the_episode_in_four_joined_parts() -> None:
    bounds = ep.segment_bounds(121)
    assert len(bounds) == 4 and bounds[0][0] == 0 and bounds[-1][1] == 120
    assert all(bounds[k][1] == bounds[k + 1][0] for k in range(3))
    assert [b - a for a, b in bounds] == [30, 30, 30, 30]
    assert ep.segment_bounds(1) == ((0, 0),) * 4


def test_figure5_defaults_to_the_learned_controller_at_8_drones_with_a_scene(
    sources: list[EvalSource],
) -> None:
    labels, table = _combined(sources)
    choice = ep.choose_episode(sources, labels, table)
    assert (choice.label, choice.drone_count, choice.episode) == ("rl [rl]", 8, 0)
    cbf = ep.choose_episode(sources, labels, table, label="cbf", drone_count=4, episode=3)
    assert (cbf.controller, cbf.source, cbf.drone_count, cbf.episode) == ("cbf", 1, 4, 3)
    with pytest.raises(ReportInputError, match="no controller 'ppo'.*allowed rl \\[rl\\], cbf"):
        ep.choose_episode(sources, labels, table, label="ppo")
    with pytest.raises(ReportInputError, match="not evaluated with 6 drones: allowed 4, 8"):
        ep.choose_episode(sources, labels, table, drone_count=6)
    with pytest.raises(ReportInputError, match="has no episode 50"):
        ep.choose_episode(sources, labels, table, episode=50)


def test_labels_of_folders_with_the_same_name_and_parent_go_up_until_they_differ(tmp_path: Path) -> None:
    """Two drive runs' evaluations are both <run>/evals/test8-full: their labels must still differ (else the
    tables keyed by label pool them into one row)."""
    paths = [tmp_path / "a-run" / "evals" / "test8", tmp_path / "b-run" / "evals" / "test8", tmp_path / "cbf"]
    assert ev._distinct_tails(paths) == ["a-run/evals/test8", "b-run/evals/test8", "cbf"]
    assert ev._distinct_tails([tmp_path / "x" / "y", tmp_path / "z" / "y"]) == ["x/y", "z/y"]
