"""Typer commands ``herdctl report`` and ``herdctl render``, ready to register on the main app::

    from herdctl.report.cli import render_command, report_command
    app.command("report")(report_command)
    app.command("render")(render_command)

Each parses its arguments, calls one library function and prints where the result went; errors are
:class:`herdctl.errors.HerdctlError` subclasses, which the main CLI shows as one line.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer


def report_command(
    folders: Annotated[
        list[Path], typer.Argument(help="Training run, evaluation or sweep folders (several compare).")
    ],
    out: Annotated[
        Path | None,
        typer.Option("--out", "-o", help="Output folder [default: <folder>/report, or runs/reports/<time>]."),
    ] = None,
    controller: Annotated[
        str | None, typer.Option("--controller", help="Figure 5's controller [default: the first not CBF].")
    ] = None,
    drones: Annotated[
        int | None, typer.Option("--drones", help="Figure 5's drone count [default: 8].")
    ] = None,
    episode: Annotated[
        int | None, typer.Option("--episode", help="Figure 5's episode [default: the first recorded].")
    ] = None,
    seed: Annotated[int, typer.Option("--seed", help="Seed of the paired differences' bootstrap.")] = 0,
) -> None:
    """Write an HTML and Markdown report (paper Figures 3-5, learning curves, collisions, comparisons)."""
    from herdctl.progress import table_console
    from herdctl.report.build import make_report
    from herdctl.report.compute import ReportOptions

    console = table_console()
    options = ReportOptions(
        episode_controller=controller, episode_drones=drones, episode=episode, bootstrap_seed=seed
    )
    report = make_report(folders, out, options, console=console)
    typer.echo(f"report: {report.html} ({report.markdown.name} and {len(report.figures)} figures beside it)")


def render_command(
    folder: Annotated[Path, typer.Argument(help="An evaluation folder.")],
    episode: Annotated[int, typer.Option("--episode", help="The episode (scenario id) to render.")],
    controller: Annotated[
        str | None, typer.Option("--controller", help="Its controller, if the folder holds several.")
    ] = None,
    drones: Annotated[
        int | None, typer.Option("--drones", help="Its drone count, if recorded for several.")
    ] = None,
    out: Annotated[
        Path | None, typer.Option("--out", "-o", help="A .gif, or .mp4 (needs ffmpeg) [default: renders/].")
    ] = None,
    fps: Annotated[float, typer.Option("--fps", help="Video frames per second.")] = 10.0,
    speed: Annotated[float, typer.Option("--speed", help="Simulated seconds per video second.")] = 1.0,
) -> None:
    """Render one evaluated episode as an animated GIF or MP4."""
    from herdctl.report.render import render_episode

    done = render_episode(
        folder, episode, controller=controller, drones=drones, out=out, fps=fps, speed=speed
    )
    typer.echo(
        f"render: {done.path} ({done.frames} frames; {done.controller}, {done.drone_count} drones, "
        f"episode {done.episode})"
    )
