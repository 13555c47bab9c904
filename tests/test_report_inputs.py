"""Reading run, evaluation and sweep folders written by herdctl's own writers (the session's tiny run, its
evaluations, a resumed run and a sweep), damaged ones included: what is recovered, what is refused."""

from __future__ import annotations

import json
import shutil
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from conftest import SWEEP_FAILURE, cut_file

from herdctl.errors import HerdctlError
from herdctl.report.errors import EmptyInputError, ReportInputError
from herdctl.report.eval_folder import load_eval_source
from herdctl.report.inputs import attempt_logs, folder_kind, load_inputs, load_sweep, load_training_run
from herdctl.report.logs import read_scene
from herdctl.report.train_data import time_to_quality
from herdctl.tracking import McapLogReader, RunFolder, flatten_metrics
from herdctl.tracking.formats import train_scene_topic


def _per_attempt(run_dir: Path, topic: str) -> list[list[dict[str, Any]]]:
    """The flat messages of ``topic`` in each attempt's log, read directly."""
    logs = [run_dir / "logs" / "train.mcap", *sorted((run_dir / "logs").glob("train-*.mcap"))]
    return [[flatten_metrics(m.data) for m in McapLogReader(p).read(topic)] for p in logs]


def _copy(folder: Path, to: Path) -> Path:
    return Path(shutil.copytree(folder, to))


@pytest.fixture(scope="module")
def eval_folder(tiny_evals: dict[str, Path]) -> Path:
    return tiny_evals["rl"]


def test_a_resumed_run_is_read_over_all_attempts_in_order(resumed_run: Path) -> None:
    assert [p.name for p in attempt_logs(resumed_run / "logs")] == ["train.mcap", "train-2.mcap"]
    first, second = _per_attempt(resumed_run, "/train/metrics")
    restart = second[0]["agent_steps"]
    repeated = [r for r in first if r["agent_steps"] >= restart]
    assert repeated, "the resume should start before the first attempt's last update"
    run = load_training_run(resumed_run)
    steps = [r["agent_steps"] for r in run.records]
    # every update once, the first attempt's up to the restart, then all of the second's
    assert steps == [r["agent_steps"] for r in first if r["agent_steps"] < restart] + [
        r["agent_steps"] for r in second
    ]
    assert steps == sorted(set(steps))
    assert run.superseded == len(repeated) and all(log.complete for log in run.logs)
    assert run.manifest.attempts == 2


def test_periodic_evaluations_are_read_over_attempts_once_each(resumed_run: Path, tiny_run) -> None:
    """/train/eval points an attempt repeated after a resume are taken once, from the later attempt."""
    first, second = _per_attempt(resumed_run, "/train/eval")
    restart = second[0]["agent_steps"]
    assert any(p["agent_steps"] >= restart for p in first), "the resume should redo an evaluation"
    run = load_training_run(resumed_run)
    expected = [p for p in first if p["agent_steps"] < restart] + second
    steps = [r["agent_steps"] for r in run.evals]
    assert steps == [p["agent_steps"] for p in expected] == sorted(set(steps))
    assert [r["evaluation"] for r in run.evals] == list(range(1, len(expected) + 1))
    assert [r["wall_s"] for r in run.evals] == [p["wall_s"] for p in expected]
    quality = time_to_quality(run.name, run.evals)
    assert quality is not None and quality.steps.tolist() == steps and quality.drone_count == 8
    assert quality.wall_s.tolist() == [p["wall_s"] for p in expected]
    assert quality.score.tolist() == [p["drones_8/effectiveness"] for p in expected]
    assert quality.score_name == "effectiveness" == expected[0]["score_name"]
    top = float(quality.score.max())
    assert quality.first_reaching(top) == int(np.flatnonzero(quality.score >= top)[0])
    assert quality.first_reaching(101.0) is None
    assert load_training_run(tiny_run.output_dir).evals == []  # train.eval off
    assert time_to_quality("off", []) is None


def test_a_truncated_log_gives_what_it_held_and_names_the_file(tiny_run, tmp_path: Path) -> None:
    path = _copy(Path(tiny_run.output_dir), tmp_path / "run")
    log = path / "logs" / "train.mcap"
    whole = len(McapLogReader(log).read("/train/metrics"))
    cut_file(log, 0.6)
    run = load_training_run(path)
    assert 0 < len(run.records) < whole
    (status,) = run.logs
    assert status.path == log and not status.complete and status.messages == len(run.records)
    assert str(log) in status.problem and "incomplete" in status.problem


def test_an_empty_or_missing_log_is_a_clear_error(tiny_run, tmp_path: Path) -> None:
    path = _copy(Path(tiny_run.output_dir), tmp_path / "run")
    (path / "logs" / "train.mcap").write_bytes(b"")  # the writer died at once
    with pytest.raises(
        EmptyInputError, match=r"has no training metrics to report .*train\.mcap is incomplete"
    ):
        load_training_run(path)
    (path / "logs" / "train.mcap").unlink()
    with pytest.raises(EmptyInputError, match=r"has no log: expected .*train\.mcap"):
        load_training_run(path)


def test_folder_kinds_and_folders_that_are_none(tmp_path: Path, tiny_run, eval_folder: Path) -> None:
    assert folder_kind(Path(tiny_run.output_dir)) == "train" and folder_kind(eval_folder) == "eval"
    (tmp_path / "empty").mkdir()
    with pytest.raises(EmptyInputError, match="not a run, evaluation or sweep folder.*it is empty"):
        folder_kind(tmp_path / "empty")
    with pytest.raises(ReportInputError, match="does not exist"):
        folder_kind(tmp_path / "nowhere")
    odd = RunFolder.create_at(tmp_path / "odd", "odd", kind="bench")
    with pytest.raises(ReportInputError, match="kind 'bench'.*reads kinds train and eval"):
        folder_kind(odd.path)
    with pytest.raises(ReportInputError, match="no folders given"):
        load_inputs([])


def test_every_input_error_is_a_herdctl_error(tmp_path: Path) -> None:
    (tmp_path / "empty").mkdir()
    with pytest.raises(HerdctlError):
        load_inputs([tmp_path / "empty"])


def test_an_eval_folder_is_read_whole(eval_folder: Path) -> None:
    source = load_eval_source(eval_folder)
    controller = source.manifest.extra["controller"]
    assert len(source.table) == 8 and len(source.series) == 8 and source.log.complete
    assert sorted(source.scenes) == [(controller, k, e) for k in (4, 8) for e in (0, 1)]
    assert source.scenario_seed == 1000 and source.notes == []  # herdctl eval's default seed
    first = source.series[0]
    assert first.dt == pytest.approx(0.1)
    assert first.series["effectiveness"].size == first.steps // 6 + 1  # 10 Hz of the 60 Hz steps
    assert (first.drone_count, first.episode) == (4, 0)


def test_an_eval_folder_without_episodes_is_empty(tmp_path: Path) -> None:
    RunFolder.create_at(tmp_path / "ev", "ev", kind="eval")
    with pytest.raises(EmptyInputError, match="has no episodes.csv"):
        load_inputs([tmp_path / "ev"])


def test_a_truncated_eval_log_keeps_the_table_and_says_what_is_missing(
    tmp_path: Path, eval_folder: Path
) -> None:
    copy = _copy(eval_folder, tmp_path / "ev")
    cut_file(copy / "logs" / "eval.mcap", 0.5)
    source = load_eval_source(copy)
    assert len(source.table) == 8 and len(source.series) < 8 and not source.log.complete
    assert any("episode series for 8 rows" in n for n in source.notes)


def test_a_summary_that_disagrees_with_the_table_is_noted(tmp_path: Path, eval_folder: Path) -> None:
    copy = _copy(eval_folder, tmp_path / "ev")
    summary = json.loads((copy / "summary.json").read_text())
    summary["rows"][0]["collisions"] += 5
    (copy / "summary.json").write_text(json.dumps(summary))
    notes = load_eval_source(copy).notes
    assert len(notes) == 1 and "summary.json says" in notes[0] and "uses episodes.csv" in notes[0]


def test_duplicate_episodes_are_refused(tmp_path: Path, eval_folder: Path) -> None:
    copy = _copy(eval_folder, tmp_path / "ev")
    lines = (copy / "episodes.csv").read_text().splitlines()
    (copy / "episodes.csv").write_text("\n".join([*lines, lines[1]]) + "\n")
    with pytest.raises(ReportInputError, match="episode 0 twice"):
        load_eval_source(copy)


def test_a_sweep_reports_its_jobs_and_says_which_failed(tiny_sweep: Path) -> None:
    assert folder_kind(tiny_sweep) == "sweep"
    runs, notes = load_sweep(tiny_sweep)
    name = tiny_sweep.name
    assert [r.name for r in runs] == [f"{name}/0", f"{name}/1"] and runs[0].group == runs[1].group
    assert [r.manifest.seed for r in runs] == [0, 1]
    assert any(f"failed: {SWEEP_FAILURE}" in n for n in notes)
    assert any("sweep job 2" in n and "left out" in n for n in notes)


def test_training_scenes_are_found_and_decoded(tiny_run) -> None:
    run = load_training_run(tiny_run.output_dir)
    logged = sorted(
        int(t.split("/")[3])
        for t in McapLogReader(run.path / "logs" / "train.mcap").topic_counts()
        if t.endswith("/scene")
    )
    assert logged and sorted(run.scene_topics) == logged
    last = logged[-1]
    frames, log = read_scene(run.scene_topics[last], train_scene_topic(last))
    cows = RunFolder.open(run.path).load_config()["env"]["cattle"]["count"]
    assert frames.drones.shape[1] >= 4 and frames.cows.shape[1:] == (cows, 2)
    assert frames.drones.shape[2] == 2 and frames.times.size == log.messages
    assert np.all(np.diff(frames.times) > 0)
