"""herdctl report end to end on folders herdctl wrote (the session's evaluations, resumed run and sweep):
every figure file written, the HTML self-contained, tables from the data, damaged input reported, and the
CLI commands as the lead will register them."""

from __future__ import annotations

import base64
import re
import shutil
from pathlib import Path

import pytest
import typer
from conftest import SWEEP_FAILURE, TINY_EVAL
from rich.console import Console

from herdctl import cli
from herdctl.report.build import FIGURE_FILES, make_report
from herdctl.report.cli import render_command, report_command
from herdctl.report.compute import ReportOptions
from herdctl.report.document import fmt
from herdctl.report.eval_data import timing_gaps
from herdctl.report.inputs import load_training_run
from herdctl.report.logs import read_scene
from herdctl.report.render import DEFAULT_FPS, frame_indices

PNG = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def drive_eval(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Strömbom's shepherd on the drive task (``task=drive``), the same tiny protocol: the drive figure's
    input (a few seconds)."""
    from herdctl.evaluate.command import evaluate

    out = tmp_path_factory.mktemp("drive-eval") / "strombom"
    return evaluate(["task=drive", "controller=strombom", *TINY_EVAL, f"out={out}"])


@pytest.fixture(scope="module")
def inputs(tiny_evals: dict[str, Path], tiny_sweep: Path, resumed_run: Path, tiny_run) -> dict[str, Path]:
    """The learned and CBF evaluations, a sweep (two seeds, a failed job), a resumed run with /train/eval,
    and the tiny run first among the runs (the report draws the first run's sampled training episode, and
    only the tiny run's short levels end episodes that get their scenes recorded)."""
    return {
        "rl": tiny_evals["rl"],
        "cbf": tiny_evals["cbf"],
        "tiny": Path(tiny_run.output_dir),
        "sweep": tiny_sweep,
        "run": resumed_run,
    }


@pytest.fixture(scope="module")
def report(inputs: dict[str, Path], tmp_path_factory: pytest.TempPathFactory):  # noqa: ANN201
    out = tmp_path_factory.mktemp("out")
    return make_report(list(inputs.values()), out, ReportOptions(resamples=200))


def test_every_figure_file_is_written_as_a_png(report) -> None:  # noqa: ANN001
    # Every figure but the drive task's, which needs task=drive evaluations (the next test).
    assert set(report.figures) == set(FIGURE_FILES) - {"drive"}
    for name, path in report.figures.items():
        assert path == report.out_dir / FIGURE_FILES[name]
        assert path.read_bytes()[:8] == PNG and path.stat().st_size > 5_000


def test_the_drive_figure_is_drawn_from_drive_evaluations_only(
    drive_eval: Path, tiny_evals: dict[str, Path], tmp_path: Path
) -> None:
    drive = make_report([drive_eval, tiny_evals["cbf"]], tmp_path / "out", ReportOptions(resamples=50))
    path = drive.figures["drive"]
    assert path == drive.out_dir / FIGURE_FILES["drive"]
    assert path.read_bytes()[:8] == PNG and path.stat().st_size > 5_000
    # Only the drive evaluation feeds it: one group per drone count, none for the encircling CBF.
    groups = sorted((g.controller, g.drone_count) for g in drive.data.drive)
    assert groups == [("strombom", 4), ("strombom", 8)]
    assert all(len(g.paths) == 4 for g in drive.data.drive)  # one herd path per episode
    assert "](drive.png)" in drive.markdown.read_text()
    # The same evaluation twice: two rows, each folder's own (not one pooled row of both).
    copy = tmp_path / "again" / drive_eval.name
    shutil.copytree(drive_eval, copy)
    twice = make_report([drive_eval, copy], tmp_path / "twice", ReportOptions(resamples=50))
    labels = sorted({g.controller for g in twice.data.drive})
    assert len(labels) == 2 and all(label.startswith("strombom [") for label in labels)
    assert all(len(g.paths) == 4 for g in twice.data.drive)
    (table,) = [t for s in twice.sections for t in s.tables if t.title == "Drive: the herd into the paddock"]
    assert len(table.rows) == 4 and {r[3] for r in table.rows} == {"4"}  # 2 folders x 2 counts, 4 each


def test_the_html_embeds_every_figure_and_the_markdown_links_them(report) -> None:  # noqa: ANN001
    html = report.html.read_text()
    embedded = re.findall(r'src="data:image/png;base64,([A-Za-z0-9+/=]+)"', html)
    assert len(embedded) == len(report.figures)
    assert {base64.b64decode(e) for e in embedded} == {p.read_bytes() for p in report.figures.values()}
    # nothing to fetch: checked outside the embedded figures, whose base64 can spell "http" by chance
    page = re.sub(r'src="data:image/png;base64,[A-Za-z0-9+/=]+"', 'src=""', html)
    assert page.count('src=""') == len(embedded)
    assert "<script" not in page and "http" not in page
    md = report.markdown.read_text()
    for name in (FIGURE_FILES[k] for k in report.figures):
        assert f"]({name})" in md
    assert f"\n- sweep job 2 (seed=2) failed: {SWEEP_FAILURE}\n" in md
    assert "<li>sweep job 2 (seed=2) failed" in html


def test_tables_carry_the_numbers_of_the_figure_data(report, inputs: dict[str, Path]) -> None:  # noqa: ANN001
    tables = {t.title: t for s in report.sections for t in s.tables}
    fig3 = tables["Final effectiveness (%) per drone count (Figure 3)"]
    assert len(fig3.rows) == len(report.data.boxes) == 2 * 2  # 2 controllers x 2 drone counts
    for row, box in zip(fig3.rows, report.data.boxes, strict=True):
        assert row[:3] == (box.label, str(box.drone_count), str(box.stats.n))
        assert row[3] == f"{box.stats.mean:.1f}"
    collisions = tables["Episodes ended by a drone-drone collision"]
    assert collisions.columns == ("drones", "rl", "cbf", "paper")
    assert [r[-1] for r in collisions.rows] == ["-", "29/100 (RL)"]
    training = tables["Training runs"]
    sweep = inputs["sweep"].name
    runs = [inputs["tiny"].name, f"{sweep}/0", f"{sweep}/1", inputs["run"].name]
    assert [r[0] for r in training.rows] == runs
    assert "Paired differences on the same scenarios" in tables
    # Figure 4's table in steps and in the seconds the figure draws; what the figure leaves out, in the notes
    timing = tables["Mean time of the first non-zero and of the peak score (Figure 4)"]
    for row, r in zip(timing.rows, report.data.timing, strict=True):
        assert r.step_s is not None and row[7] == fmt(r.seconds(r.first_nonzero_mean), 2)
    assert r.step_s == pytest.approx(1 / 60)  # the tiny evaluations' 60 Hz control (conf/env)
    labels = [lab.label for lab in report.data.labels]
    gaps = [f"Figure 4: {gap}" for gap in timing_gaps(report.data.timing, labels, 8)]
    assert [n for n in report.data.notes if n.startswith("Figure 4: ")] == gaps


def test_the_time_to_quality_table_holds_the_best_and_last_evaluation(
    report,  # noqa: ANN001
    inputs: dict[str, Path],
) -> None:
    """Only the run that logged /train/eval (every 1000 agent-steps, 2 episodes at 4 and 8 drones) has a
    curve: its points over both attempts, each once."""
    (quality,) = report.data.quality
    points = load_training_run(inputs["run"]).evals
    assert quality.run == inputs["run"].name and quality.drone_count == 8
    assert quality.steps.tolist() == [p["agent_steps"] for p in points] and len(points) >= 3
    tables = {t.title: t for s in report.sections for t in s.tables}
    (row,) = tables["Time to quality (periodic evaluation during training)"].rows
    best = quality.best
    assert best is not None and best == int(quality.score.argmax())
    assert row[:3] == (inputs["run"].name, "8", f"{len(points)} x 2, dev seed 1000, shield drones")
    assert row[3:6] == (
        f"{quality.score[best]:.1f}",
        f"{int(quality.steps[best]):,}",
        f"{quality.wall_s[best]:.0f}",
    )
    assert row[6:9] == (
        f"{quality.score[-1]:.1f}",
        f"{int(quality.steps[-1]):,}",
        f"{quality.wall_s[-1]:.0f}",
    )
    assert row[9] == str(sum(int(p["drones_8/collisions"]) for p in points))


def test_seeds_of_one_config_become_one_band(report) -> None:  # noqa: ANN001
    groups = report.data.curve_groups
    assert [len(g.curves) for g in groups] == [1, 2, 1]  # the tiny run, the sweep's seeds, the resumed run
    band = groups[1].bands["success_rate"]
    assert band.count.max() == 2 and groups[0].bands == groups[2].bands == {}


def test_a_truncated_log_is_reported_by_name(inputs: dict[str, Path], tmp_path: Path) -> None:
    run = tmp_path / "killed"
    shutil.copytree(inputs["run"], run)
    log = run / "logs" / "train.mcap"
    log.write_bytes(log.read_bytes()[: log.stat().st_size // 2])
    # Wide enough that the path is never wrapped, however deep the temporary folder (xdist's are deeper).
    console = Console(record=True, width=1000)
    report = make_report([run], tmp_path / "out", console=console)
    assert [log.path for log in report.data.incomplete] == [log]
    for text in (report.html.read_text(), report.markdown.read_text(), console.export_text()):
        assert "Incomplete MCAP files" in text and str(log) in text
    assert set(report.figures) == {"learning_curves", "time_to_quality"}  # (this run recorded no scene)


def test_the_default_output_folder_of_one_folder_is_inside_it(
    inputs: dict[str, Path], tmp_path: Path
) -> None:
    folder = tmp_path / "rl"
    shutil.copytree(inputs["rl"], folder)
    report = make_report([folder])
    assert report.out_dir == folder / "report" and report.html.is_file()
    assert set(report.figures) == {"fig3", "fig4", "fig5"}


def test_an_eval_folder_without_its_log_still_gives_the_table_figures(
    inputs: dict[str, Path], tmp_path: Path
) -> None:
    folder = tmp_path / "rl"
    shutil.copytree(inputs["rl"], folder)
    (folder / "logs" / "eval.mcap").unlink()
    report = make_report([folder], tmp_path / "out")
    assert set(report.figures) == {"fig3", "fig4", "fig5"}
    figure = report.data.episode_figure
    assert figure.segments is None and figure.episode is None and figure.bands == {}
    assert figure.convergence["rl"].size > 0  # (h) comes from episodes.csv
    notes = report.data.notes
    assert any("has no logs/eval.mcap" in n for n in notes) and any("no scene recorded" in n for n in notes)


def _app() -> typer.Typer:
    app = typer.Typer()
    app.command("report")(report_command)
    app.command("render")(render_command)
    return app


def test_the_cli_writes_a_report(
    inputs: dict[str, Path],
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
) -> None:
    monkeypatch.setattr(cli, "app", _app())
    out = tmp_path / "cli"
    code = cli.main(["report", str(inputs["rl"]), str(inputs["cbf"]), "--out", str(out), "--drones", "4"])
    assert code == 0
    printed = capsys.readouterr().out
    assert f"report: {out / 'report.html'}" in printed and "29/100 (RL)" in printed
    assert "rl, 4 drones, episode 0" in (out / "report.html").read_text()


def test_the_cli_renders_an_episode(
    inputs: dict[str, Path],
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
) -> None:
    monkeypatch.setattr(cli, "app", _app())
    out = tmp_path / "ep.gif"
    code = cli.main(
        ["render", str(inputs["rl"]), "--episode", "1", "--drones", "8", "--speed", "4", "--out", str(out)]
    )
    assert code == 0 and out.read_bytes()[:6] == b"GIF89a"
    frames, _ = read_scene(inputs["rl"] / "logs" / "eval.mcap", "/eval/scenes/rl/8/1")
    shown = frame_indices(frames.times, DEFAULT_FPS, 4.0).size
    assert f"render: {out} ({shown} frames; rl, 8 drones, episode 1)" in capsys.readouterr().out


def test_the_cli_shows_an_empty_folder_as_one_line(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.setattr(cli, "app", _app())
    (tmp_path / "empty").mkdir()
    code = cli.main(["report", str(tmp_path / "empty")])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and "Traceback" not in err
    assert err.startswith("error: ") and "it is empty" in err
