"""``herdctl runs``: the registry's commands (registered in :mod:`herdctl.cli` as a sub-app).

::

    herdctl runs [--status S] [--name PATTERN] [--kind K] [--sort started|steps|level|effectiveness]
    herdctl runs show ID
    herdctl runs compare ID ID [ID ...]
    herdctl runs latest [-n N] [--status S] [--name PATTERN] [--kind K]     # folder paths, for scripts
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from herdctl.registry.records import SORT_KEYS, STATUSES, RegistryError

runs_app = typer.Typer(
    help="The run registry: list, show and compare the runs under runs/ (ids: any unique prefix).",
    invoke_without_command=True,
)

RootOption = Annotated[
    Path | None,
    typer.Option("--root", help="The folder holding the runs (default: runs).", show_default=False),
]
StatusOption = Annotated[
    str | None, typer.Option("--status", help=f"Only runs with this status: {', '.join(STATUSES)}.")
]
NameOption = Annotated[
    str | None, typer.Option("--name", help="Only runs of this name (shell pattern: 'smoke*').")
]
KindOption = Annotated[str | None, typer.Option("--kind", help="Only runs of this kind: train, eval.")]


def _root(ctx: typer.Context, root: Path | None) -> Path:
    """A subcommand's --root, else the group's (``herdctl runs --root R show ID``), else runs/."""
    if root is not None:
        return root
    parent = ctx.parent.params.get("root") if ctx.parent is not None else None
    return parent if parent is not None else Path("runs")


@runs_app.callback()
def runs_command(
    ctx: typer.Context,
    status: StatusOption = None,
    name: NameOption = None,
    kind: KindOption = None,
    sort: Annotated[
        str, typer.Option("--sort", help=f"Order: {', '.join(SORT_KEYS)} (best first).")
    ] = "started",
    root: RootOption = None,
) -> None:
    """List runs: id, name, kind, status (dead: its process is gone), level reached, best effectiveness at 8
    drones, agent-steps, wall time, overrides. Newest first unless --sort says otherwise."""
    from herdctl.progress import table_console
    from herdctl.registry.records import list_runs
    from herdctl.registry.render import runs_caption, runs_table

    if ctx.invoked_subcommand is not None:
        given = [f"--{k}" for k, v in (("status", status), ("name", name), ("kind", kind)) if v is not None]
        if given or sort != "started":
            given += ["--sort"] if sort != "started" else []
            raise RegistryError(
                f"{', '.join(given)} filter the listing: give them to `herdctl runs` (or `runs latest`), "
                f"not to `runs {ctx.invoked_subcommand}`"
            )
        return
    scan, records = list_runs(_root(ctx, root), status=status, name=name, kind=kind, sort=sort)
    out = table_console()
    if records:
        out.print(runs_table(records))
    out.print(runs_caption(records, scan))
    for problem in scan.problems:
        typer.echo(f"warning: skipped damaged run folder {problem}", err=True)


@runs_app.command("show")
def show_command(
    ctx: typer.Context,
    run_id: Annotated[
        str, typer.Argument(metavar="ID", help="A unique prefix of the run id, or a run folder.")
    ],
    root: RootOption = None,
) -> None:
    """Show one run: manifest, curriculum progress, checkpoints, evaluations and its composed config."""
    from herdctl.progress import table_console
    from herdctl.registry.details import run_details
    from herdctl.registry.records import resolve_run, scan_runs
    from herdctl.registry.render import details_renderables

    details = run_details(resolve_run(scan_runs(_root(ctx, root)), run_id))
    out = table_console()
    for renderable in details_renderables(details):
        out.print(renderable)


@runs_app.command("compare")
def compare_command(
    ctx: typer.Context,
    run_ids: Annotated[list[str], typer.Argument(metavar="ID ID [ID ...]", help="Two or more runs.")],
    root: RootOption = None,
) -> None:
    """Compare runs side by side: key metrics, and every config key whose value differs."""
    from herdctl.progress import table_console
    from herdctl.registry.details import compare_runs
    from herdctl.registry.records import resolve_runs, scan_runs
    from herdctl.registry.render import comparison_renderables

    comparison = compare_runs(resolve_runs(scan_runs(_root(ctx, root)), run_ids))
    out = table_console()
    for renderable in comparison_renderables(comparison):
        out.print(renderable)


@runs_app.command("latest")
def latest_command(
    ctx: typer.Context,
    count: Annotated[int, typer.Option("-n", help="How many runs, newest first.")] = 1,
    status: StatusOption = None,
    name: NameOption = None,
    kind: KindOption = None,
    root: RootOption = None,
) -> None:
    """Print the folders of the newest runs matching the filters, one a line (e.g. for make eval)."""
    from herdctl.registry.records import latest_runs, scan_runs

    for record in latest_runs(scan_runs(_root(ctx, root)), count, status=status, name=name, kind=kind):
        typer.echo(str(record.path))
