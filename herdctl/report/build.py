"""``herdctl report``: from run, evaluation and sweep folders to figures, tables, HTML and Markdown.

:func:`~herdctl.report.compute.compute_report` reads nothing but what
:func:`~herdctl.report.inputs.load_inputs` gave it and returns every number behind every figure and table;
:mod:`~herdctl.report.sections` lays them out as tables and sections; :func:`make_report` loads the
folders, computes, draws, writes and prints. Files written to the output folder:

- ``report.html`` (self-contained, figures embedded) and ``report.md`` (links the PNGs);
- ``fig3_effectiveness.png``, ``fig4_timing.png``, ``fig5_episode.png`` when there are evaluations;
- ``learning_curves.png`` and ``train_episode.png`` (a sampled training episode) when there are runs;
- ``time_to_quality.png`` when a run logged periodic evaluations (``train.eval``, ``/train/eval``).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from datetime import datetime
from pathlib import Path
from typing import TYPE_CHECKING

from rich.console import Console
from rich.markup import escape

from herdctl.report.document import Section, render_html, render_markdown, rich_table
from herdctl.report.inputs import (
    load_inputs,
)

if TYPE_CHECKING:
    from matplotlib.figure import Figure

from herdctl.report.compute import ReportData, ReportOptions, compute_report
from herdctl.report.sections import report_sections

FIGURE_FILES: dict[str, str] = {
    "fig3": "fig3_effectiveness.png",
    "fig4": "fig4_timing.png",
    "fig5": "fig5_episode.png",
    "learning_curves": "learning_curves.png",
    "train_episode": "train_episode.png",
    "time_to_quality": "time_to_quality.png",
    "drive": "drive.png",
}


@dataclass(frozen=True)
class Report:
    """A written report.

    :param out_dir: the folder it was written to.
    :param html: ``report.html``.
    :param markdown: ``report.md``.
    :param figures: figure name (:data:`FIGURE_FILES`) -> PNG path.
    :param sections: its sections (tables included).
    :param data: the numbers behind it.
    """

    out_dir: Path
    html: Path
    markdown: Path
    figures: dict[str, Path]
    sections: list[Section]
    data: ReportData


def draw_figures(data: ReportData, out_dir: Path) -> dict[str, Path]:
    """Draw and write every figure the data allows; returns name -> path."""
    from herdctl.report import plots, train_plots

    figures: dict[str, Path] = {}
    labels = list(data.labels)

    def write(name: str, fig: Figure) -> None:
        figures[name] = plots.save_png(fig, out_dir / FIGURE_FILES[name])
        fig.clear()

    if data.inputs.evals:
        write("fig3", plots.plot_effectiveness_boxes(data.boxes, labels))
        write("fig4", plots.plot_timing(data.timing, labels))
    if data.episode_figure is not None:
        write("fig5", plots.plot_episode(data.episode_figure))
    if data.drive:
        write("drive", plots.plot_drive(data.drive))
    if data.curve_groups:
        write("learning_curves", train_plots.plot_learning_curves(data.curve_groups))
    if data.quality:
        write("time_to_quality", train_plots.plot_time_to_quality(data.quality))
    if data.train_segments is not None:
        write("train_episode", plots.plot_trajectory(data.train_segments, data.train_segments_title))
    return figures


def default_out_dir(folders: Sequence[str | Path], now: datetime | None = None) -> Path:
    """``<folder>/report`` for one folder; ``runs/reports/<date>_<time>`` for several (``runs/`` is ignored
    by git, so a report never leaves the checkout dirty for the manifests made after it)."""
    if len(folders) == 1:
        return Path(folders[0]) / "report"
    moment = now or datetime.now()
    return Path("runs") / "reports" / moment.strftime("%Y-%m-%d_%H-%M-%S")


def make_report(
    folders: Sequence[str | Path],
    out: str | Path | None = None,
    options: ReportOptions = ReportOptions(),
    console: Console | None = None,
) -> Report:
    """Read ``folders``, write the report to ``out`` (default :func:`default_out_dir`), and print its key
    tables to ``console`` when one is given.

    :raises ReportInputError: a folder that is missing, empty, of an unknown kind or damaged.
    """
    inputs = load_inputs(folders)
    data = compute_report(inputs, options)
    out_dir = Path(out) if out is not None else default_out_dir(folders)
    out_dir.mkdir(parents=True, exist_ok=True)
    figures = draw_figures(data, out_dir)
    sections = report_sections(data, figures)
    title = "herdctl report: " + ", ".join(Path(f).name for f in folders)
    intro = [
        f"made {datetime.now().astimezone().isoformat(timespec='seconds')} from {len(inputs.runs)} training "
        f"run(s) and {len(inputs.evals)} evaluation folder(s)",
        *[f"incomplete: {log.path}" for log in data.incomplete],
    ]
    html_path = out_dir / "report.html"
    md_path = out_dir / "report.md"
    html_path.write_text(render_html(title, intro, sections), encoding="utf-8")
    md_path.write_text(render_markdown(title, intro, sections, out_dir), encoding="utf-8")
    if console is not None:
        print_sections(console, sections)
    return Report(out_dir, html_path, md_path, figures, sections, data)


def print_sections(console: Console, sections: Sequence[Section]) -> None:
    """The report's tables and notes for a terminal."""
    for s in sections:
        for item in s.items:
            console.print(f"[yellow]note:[/yellow] {escape(item)}")
        for t in s.tables:
            console.print(rich_table(t))
