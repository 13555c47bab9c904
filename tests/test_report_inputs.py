"""Reading run, evaluation and sweep folders, damaged ones included: what is recovered, what is refused."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from herdctl.errors import HerdctlError
from herdctl.report.errors import EmptyInputError, ReportInputError
from herdctl.report.inputs import (
    attempt_logs,
    folder_kind,
    load_eval_source,
    load_inputs,
    load_sweep,
    load_training_run,
    read_scene,
)
from herdctl.report.synthetic import write_synthetic_eval, write_synthetic_run, write_synthetic_sweep
from herdctl.report.train_data import time_to_quality
from herdctl.tracking import McapLogReader, RunFolder
from herdctl.tracking.formats import train_scene_topic

SMALL = {"levels": 3, "updates_per_level": 10, "steps_per_update": 1000}


def _cut(path: Path, fraction: float) -> None:
    """Cut a file as a killed writer leaves it."""
    data = path.read_bytes()
    path.write_bytes(data[: int(len(data) * fraction)])


@pytest.fixture(scope="module")
def eval_folder(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("eval")
    return write_synthetic_eval(root / "rl", drone_counts=(4, 8), episodes=4, duration_s=10.0)


def test_a_resumed_run_is_read_over_all_attempts_in_order(tmp_path: Path) -> None:
    path = write_synthetic_run(tmp_path / "run", attempts=3, resume_back=4, **SMALL)
    assert [p.name for p in attempt_logs(path / "logs")] == ["train.mcap", "train-2.mcap", "train-3.mcap"]
    run = load_training_run(path)
    steps = [r["agent_steps"] for r in run.records]
    assert steps == sorted(set(steps)) and len(steps) == 30  # every update once, superseded ones dropped
    assert run.superseded == 8 and all(log.complete for log in run.logs)
    assert run.manifest.attempts == 3


def test_periodic_evaluations_are_read_over_attempts_once_each(tmp_path: Path) -> None:
    """/train/eval points an attempt repeated after a resume are taken once, from the later attempt."""
    path = write_synthetic_run(tmp_path / "run", attempts=3, resume_back=4, eval_every=3, **SMALL)
    run = load_training_run(path)
    steps = [r["agent_steps"] for r in run.evals]
    assert steps == sorted(set(steps)) and len(steps) == 10  # 30 updates, one evaluation every 3
    assert [r["evaluation"] for r in run.evals] == list(range(1, 11))
    quality = time_to_quality(run.name, run.evals)
    assert quality is not None and quality.steps.tolist() == steps and quality.drone_count == 8
    assert quality.wall_s.tolist() == [12.0 * k for k in range(1, 11)]
    assert quality.first_reaching(80.0) == int(np.flatnonzero(quality.effectiveness >= 80.0)[0])
    assert quality.first_reaching(101.0) is None
    assert load_training_run(write_synthetic_run(tmp_path / "off", **SMALL)).evals == []
    assert time_to_quality("off", []) is None


def test_a_truncated_log_gives_what_it_held_and_names_the_file(tmp_path: Path) -> None:
    path = write_synthetic_run(tmp_path / "run", scene_every=0, chunk_size=4096, **SMALL)
    log = path / "logs" / "train.mcap"
    whole = len(McapLogReader(log).read("/train/metrics"))
    _cut(log, 0.6)
    run = load_training_run(path)
    assert 0 < len(run.records) < whole
    (status,) = run.logs
    assert status.path == log and not status.complete and status.messages == len(run.records)
    assert str(log) in status.problem and "incomplete" in status.problem


def test_an_empty_or_missing_log_is_a_clear_error(tmp_path: Path) -> None:
    path = write_synthetic_run(tmp_path / "run", **SMALL)
    (path / "logs" / "train.mcap").write_bytes(b"")  # the writer died at once
    with pytest.raises(
        EmptyInputError, match=r"has no training metrics to report .*train\.mcap is incomplete"
    ):
        load_training_run(path)
    (path / "logs" / "train.mcap").unlink()
    with pytest.raises(EmptyInputError, match=r"has no log: expected .*train\.mcap"):
        load_training_run(path)


def test_folder_kinds_and_folders_that_are_none(tmp_path: Path, eval_folder: Path) -> None:
    run = write_synthetic_run(tmp_path / "run", **SMALL)
    assert folder_kind(run) == "train" and folder_kind(eval_folder) == "eval"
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
    assert len(source.table) == 8 and len(source.series) == 8 and source.log.complete
    assert sorted(source.scenes) == [("learned", k, e) for k in (4, 8) for e in (0, 1)]
    assert source.scenario_seed == 0 and source.notes == []
    first = source.series[0]
    assert first.dt == pytest.approx(0.1) and first.series["effectiveness"].size == 101


def test_an_eval_folder_without_episodes_is_empty(tmp_path: Path) -> None:
    RunFolder.create_at(tmp_path / "ev", "ev", kind="eval")
    with pytest.raises(EmptyInputError, match="has no episodes.csv"):
        load_inputs([tmp_path / "ev"])


def test_a_truncated_eval_log_keeps_the_table_and_says_what_is_missing(
    tmp_path: Path, eval_folder: Path
) -> None:
    copy = tmp_path / "ev"
    shutil.copytree(eval_folder, copy)
    _cut(copy / "logs" / "eval.mcap", 0.5)
    source = load_eval_source(copy)
    assert len(source.table) == 8 and len(source.series) < 8 and not source.log.complete
    assert any("episode series for 8 rows" in n for n in source.notes)


def test_a_summary_that_disagrees_with_the_table_is_noted(tmp_path: Path, eval_folder: Path) -> None:
    copy = tmp_path / "ev"
    shutil.copytree(eval_folder, copy)
    summary = json.loads((copy / "summary.json").read_text())
    summary["rows"][0]["collisions"] += 5
    (copy / "summary.json").write_text(json.dumps(summary))
    notes = load_eval_source(copy).notes
    assert len(notes) == 1 and "summary.json says" in notes[0] and "uses episodes.csv" in notes[0]


def test_duplicate_episodes_are_refused(tmp_path: Path, eval_folder: Path) -> None:
    copy = tmp_path / "ev"
    shutil.copytree(eval_folder, copy)
    lines = (copy / "episodes.csv").read_text().splitlines()
    (copy / "episodes.csv").write_text("\n".join([*lines, lines[1]]) + "\n")
    with pytest.raises(ReportInputError, match="episode 0 twice"):
        load_eval_source(copy)


def test_a_sweep_reports_its_jobs_and_says_which_failed(tmp_path: Path) -> None:
    sweep = write_synthetic_sweep(tmp_path / "sweep", seeds=(0, 1), failed=1, **SMALL)
    assert folder_kind(sweep) == "sweep"
    runs, notes = load_sweep(sweep)
    assert [r.name for r in runs] == ["sweep/0", "sweep/1"] and runs[0].group == runs[1].group
    assert any("failed: ConfigError: synthetic failure" in n for n in notes)
    assert any("sweep job 2" in n and "left out" in n for n in notes)


def test_training_scenes_are_found_and_decoded(tmp_path: Path) -> None:
    run = load_training_run(write_synthetic_run(tmp_path / "run", scene_every=10, **SMALL))
    assert sorted(run.scene_topics) == [1, 2, 3]
    frames, log = read_scene(run.scene_topics[3], train_scene_topic(3))
    assert frames.drones.shape[1:] == (8, 2) and frames.cows.shape[1:] == (16, 2)
    assert frames.times[0] == 0.0 and frames.times.size == log.messages
