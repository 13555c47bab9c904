"""The whole pipeline on real outputs: a tiny training run, its evaluation and a CBF baseline, one report."""

from __future__ import annotations

import csv
import shutil
from pathlib import Path

import pytest

from herdctl.evaluate.command import evaluate
from herdctl.report.build import make_report

SMALL = ["eval.drone_counts=[4,8]", "eval.episodes=4", "eval.episode_seconds=6", "eval.trajectory_episodes=1"]


def test_train_eval_report(tiny_run, tmp_path: Path) -> None:
    run_dir = shutil.copytree(tiny_run.output_dir, tmp_path / "run")  # the shared run is read-only
    learned = evaluate([f"run={run_dir}", *SMALL])
    baseline = evaluate(["controller=cbf", *SMALL, f"out={tmp_path / 'cbf'}"])
    report = make_report([run_dir, learned, baseline], out=tmp_path / "report")
    assert report.html.is_file() and report.markdown.is_file()
    assert {"fig3", "fig4", "fig5", "learning_curves"} <= set(report.figures)
    assert all(path.is_file() and path.stat().st_size > 0 for path in report.figures.values())
    # Figure 3's boxes hold exactly the final effectiveness of the episodes in the two tables.
    expected: dict[tuple[str, int], list[float]] = {}
    for folder in (learned, baseline):
        with open(folder / "episodes.csv") as fh:
            for row in csv.DictReader(fh):
                key = (row["controller"], int(row["drone_count"]))
                expected.setdefault(key, []).append(float(row["final_effectiveness"]))
    boxes = {(b.label, b.drone_count): b for b in report.data.boxes}
    assert set(boxes) == set(expected)  # one box per controller and drone count
    for key, values in expected.items():
        assert sorted(boxes[key].values) == pytest.approx(sorted(values))
    assert len(report.data.paired) > 0  # learned vs cbf, paired on the same scenarios
    # The learning curves cover all seven curriculum levels of the run.
    ((_, curve),) = report.data.run_curves
    assert [span.level for span in curve.levels] == list(range(1, 8))
