"""Report: the paper's figures and tables, and comparisons, from tracked runs and evaluations.

Reads files only (never re-runs anything): training runs (``manifest.json``, ``logs/train*.mcap``),
evaluation folders (``episodes.csv``, ``summary.json``, ``logs/eval.mcap``) and sweeps (``sweep.json``).
Damaged MCAP files are read up to their last whole chunk and named in the report.

::

    from herdctl.report import make_report, render_episode
    report = make_report(["runs/2026-12-14/17-10-42-eval-rl", "runs/2026-12-14/17-20-00-eval-cbf"])
    report.html, report.figures["fig3"]           # report.html, fig3_effectiveness.png, ...
    render_episode("runs/2026-12-14/17-10-42-eval-rl", episode=0, drones=8)

Layers, each using only those above it:

- :mod:`~herdctl.report.table`, :mod:`~herdctl.report.logs` (MCAP logs), :mod:`~herdctl.report.eval_folder`,
  :mod:`~herdctl.report.inputs`: reading folders into typed data;
- :mod:`~herdctl.report.stats`, :mod:`~herdctl.report.eval_data`, :mod:`~herdctl.report.episode_data`,
  :mod:`~herdctl.report.train_data`: the numbers behind every figure and table (pure functions, tested
  against ``episodes.csv``);
- :mod:`~herdctl.report.plots`, :mod:`~herdctl.report.train_plots` (matplotlib, Agg),
  :mod:`~herdctl.report.document` (HTML, Markdown, rich);
- :mod:`~herdctl.report.compute` (every number of a report), :mod:`~herdctl.report.sections` (its tables and
  sections);
- :mod:`~herdctl.report.build` (``herdctl report``), :mod:`~herdctl.report.render` (``herdctl render``);
- :mod:`~herdctl.report.cli`: the two Typer commands.

matplotlib is imported only when figures are drawn.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from herdctl.report.errors import EmptyInputError, RenderError, ReportError, ReportInputError

if TYPE_CHECKING:
    from herdctl.report.build import Report, make_report
    from herdctl.report.compute import ReportOptions
    from herdctl.report.render import Rendered, render_episode

__all__ = [
    "EmptyInputError",
    "RenderError",
    "Rendered",
    "Report",
    "ReportError",
    "ReportInputError",
    "ReportOptions",
    "make_report",
    "render_episode",
]

_LAZY = {
    "Report": "herdctl.report.build",
    "ReportOptions": "herdctl.report.compute",
    "make_report": "herdctl.report.build",
    "Rendered": "herdctl.report.render",
    "render_episode": "herdctl.report.render",
}


def __getattr__(name: str) -> Any:
    """Import the report's entry points on first use (they pull in matplotlib)."""
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'herdctl.report' has no attribute {name!r}")
    import importlib

    return getattr(importlib.import_module(module), name)
