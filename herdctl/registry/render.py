"""Rich tables of the registry's records, run details and comparisons (what the ``runs`` commands print)."""

from __future__ import annotations

from datetime import datetime
from pathlib import Path
from typing import Any

from rich import box
from rich.console import RenderableType
from rich.panel import Panel
from rich.syntax import Syntax
from rich.table import Table
from rich.text import Text

from herdctl.registry.details import ABSENT, Comparison, RunDetails
from herdctl.registry.records import EVAL_DRONES, RunRecord, Scan

NONE = "-"
STATUS_STYLES = {
    "completed": "green",
    "running": "cyan",
    "interrupted": "yellow",
    "failed": "red",
    "dead": "bold red",
}


# -- values ----------------------------------------------------------------------------------------------
def format_steps(steps: int | None) -> str:
    """Agent-steps in short form: ``950``, ``36.8k``, ``368k``, ``1.25M``."""
    if steps is None:
        return NONE
    if steps < 1_000:
        return str(steps)
    if steps < 10_000:
        return f"{steps / 1e3:.2f}k"
    if steps < 100_000:
        return f"{steps / 1e3:.1f}k"
    if steps < 1_000_000:
        return f"{steps / 1e3:.0f}k"
    return f"{steps / 1e6:.3g}M"


def format_duration(seconds: float | None) -> str:
    """``23.7s``, ``4m10s``, ``2h03m``, ``3d04h``."""
    if seconds is None:
        return NONE
    if seconds < 60:
        return f"{seconds:.1f}s"
    minutes, secs = divmod(int(round(seconds)), 60)
    if minutes < 60:
        return f"{minutes}m{secs:02d}s"
    hours, minutes = divmod(minutes, 60)
    if hours < 24:
        return f"{hours}h{minutes:02d}m"
    days, hours = divmod(hours, 24)
    return f"{days}d{hours:02d}h"


def format_level(record: RunRecord) -> str:
    """``7 herding-2`` (the level reached, counted from 1, and its name)."""
    if record.level is None:
        return NONE
    return f"{record.level} {record.level_name}" if record.level_name else str(record.level)


def format_effectiveness(value: float | None, unit: bool = True) -> str:
    """An effectiveness (paper section 4.2: the percentage of the herd enclosed) with its unit, ``55.0%``,
    or ``55.0`` under a header that names the %."""
    return NONE if value is None else f"{value:.1f}{'%' if unit else ''}"


def format_time(moment: datetime | str | None) -> str:
    if moment is None:
        return NONE
    if isinstance(moment, str):
        moment = datetime.fromisoformat(moment)
    return f"{moment.astimezone():%Y-%m-%d %H:%M:%S}"


def status_text(status: str | None) -> Text:
    return Text(status or NONE, style=STATUS_STYLES.get(status or "", ""))


def format_value(value: Any) -> str:
    """A config or metric value in a table cell."""
    if value is ABSENT:
        return "(absent)"
    if value is None:
        return NONE
    if isinstance(value, bool):
        return str(value).lower()
    if isinstance(value, float):
        return f"{value:.6g}"
    if isinstance(value, datetime):
        return format_time(value)
    if isinstance(value, list | tuple):
        return "[" + ", ".join(format_value(v) for v in value) + "]"
    return str(value)


# -- tables ----------------------------------------------------------------------------------------------
def common_overrides(records: list[RunRecord]) -> tuple[str, ...]:
    """The overrides every one of several runs has (shown once under the table, not in each row)."""
    if len(records) < 2:
        return ()
    shared = set(records[0].overrides).intersection(*(r.overrides for r in records[1:]))
    return tuple(o for o in records[0].overrides if o in shared)


def runs_table(records: list[RunRecord]) -> Table:
    """``herdctl runs``: one row per run; overrides common to all rows are left to :func:`runs_caption`."""
    common = set(common_overrides(records))
    table = Table(header_style="bold", box=box.SIMPLE_HEAD, show_edge=False, pad_edge=False)
    table.add_column("id", style="bold", no_wrap=True)
    for name in ("name", "kind", "status", "level"):
        table.add_column(name, no_wrap=True)
    for name in (f"eff@{EVAL_DRONES} %", "steps", "wall"):
        table.add_column(name, justify="right", no_wrap=True)
    table.add_column("started", no_wrap=True)
    table.add_column("overrides", overflow="fold", min_width=20)
    for r in records:
        table.add_row(
            r.short_id,
            r.name,
            r.kind,
            status_text(r.status),
            format_level(r),
            format_effectiveness(r.best_effectiveness, unit=False),
            format_steps(r.steps),
            format_duration(r.wall_s),
            f"{r.started.astimezone():%Y-%m-%d %H:%M}",
            " ".join(o for o in r.overrides if o not in common) or NONE,
        )
    return table


def runs_caption(records: list[RunRecord], scan: Scan) -> Text:
    """``3 of 12 runs under runs``, and the overrides all rows share, under the table."""
    total = len(scan.records)
    shown = f"{len(records)} of {total}" if len(records) != total else str(total)
    text = f"{shown} run{'s' if total != 1 else ''} under {scan.root}"
    common = common_overrides(records)
    if common:
        text += f"; overrides of every run shown: {' '.join(common)}"
    return Text(text, style="dim")


def details_renderables(details: RunDetails) -> list[RenderableType]:
    """``herdctl runs show``: the manifest, curriculum progress, checkpoints, evaluations and config."""
    r = details.record
    m = r.manifest
    out: list[RenderableType] = []

    info = Table.grid(padding=(0, 2))
    info.add_column(style="bold", no_wrap=True)
    info.add_column(overflow="fold")
    rate = m.extra.get("agent_steps_per_s")
    rows: list[tuple[str, Any]] = [
        ("id", m.run_id),
        ("name", m.name),
        ("kind", m.kind),
        ("status", status_text(r.status)),
        ("folder", str(r.path)),
        ("sweep", str(r.sweep) if r.sweep else None),
        ("seed", m.seed),
        ("level reached", format_level(r)),
        (f"best effectiveness ({EVAL_DRONES} drones)", format_effectiveness(r.best_effectiveness)),
        ("agent-steps", f"{r.steps:,}" if r.steps is not None else None),
        ("agent-steps/s", f"{rate:,.0f}" if isinstance(rate, int | float) else None),
        ("wall time", format_duration(r.wall_s)),
        ("started", format_time(m.started_at)),
        ("ended", format_time(m.ended_at)),
        ("attempts", m.attempts),
        ("process", f"pid {m.pid} on {m.host}"),
        ("git", f"{m.git_revision}{' (uncommitted changes)' if m.git_dirty else ''}"),
        ("herdctl / python", f"{m.herdctl_version} / {m.python}"),
        ("command", " ".join(m.argv)),
        ("overrides", " ".join(m.overrides) or None),
        ("error", m.error),
    ]
    for label, value in rows:
        if value is None:
            continue
        info.add_row(label, value if isinstance(value, Text) else str(value))
    out.append(Panel(info, title=f"run {r.short_id}", title_align="left", expand=False))

    if details.levels:
        levels = Table(title="curriculum", title_justify="left", header_style="bold")
        for name, justify in (("level", "right"), ("name", "left"), ("mastered", "left")):
            levels.add_column(name, justify=justify)  # type: ignore[arg-type]
        for name in ("success %", "episodes", "agent-steps"):
            levels.add_column(name, justify="right")
        for p in details.levels:
            levels.add_row(
                str(p.level),
                p.name or NONE,
                format_value(p.mastered),
                NONE if p.success_rate is None else f"{100 * p.success_rate:.0f}",
                format_value(p.episodes),
                format_steps(p.agent_steps),
            )
        out.append(levels)

    if details.checkpoints:
        ckpts = Table(title="checkpoints", title_justify="left", header_style="bold")
        ckpts.add_column("file", overflow="fold")
        ckpts.add_column("role")
        ckpts.add_column("size", justify="right")
        ckpts.add_column("written")
        for c in details.checkpoints:
            ckpts.add_row(
                _relative(c.path, r.path), c.role, f"{c.size_bytes / 1e6:.2f} MB", format_time(c.modified)
            )
        out.append(ckpts)
    else:
        out.append(Text("checkpoints: none", style="dim"))

    if details.evaluations:
        counts = sorted({n for e in details.evaluations for n in e.drone_counts})
        evals = Table(title="evaluations (mean effectiveness per drone count, %)", title_justify="left")
        evals.header_style = "bold"
        evals.add_column("folder", overflow="fold")
        evals.add_column("controller")
        evals.add_column("status")
        evals.add_column("episodes", justify="right")
        for n in counts:
            evals.add_column(f"{n} drones", justify="right")
        for e in details.evaluations:
            if e.error:
                evals.add_row(_relative(e.path, r.path), Text(e.error, style="red"))
                continue
            episodes = sorted({row.get("episodes") for row in e.rows if isinstance(row.get("episodes"), int)})
            evals.add_row(
                _relative(e.path, r.path),
                e.controller or NONE,
                status_text(e.status),
                "/".join(map(str, episodes)) or NONE,
                *(format_effectiveness(e.effectiveness(n), unit=False) for n in counts),
            )
        out.append(evals)
    else:
        out.append(Text("evaluations: none", style="dim"))

    if details.config_yaml is not None:
        config = Syntax(details.config_yaml.rstrip(), "yaml")
        out.append(Panel(config, title=".hydra/config.yaml", title_align="left", expand=False))
    else:
        out.append(Text(f"config: {details.config_error}", style="red"))
    return out


def comparison_renderables(comparison: Comparison) -> list[RenderableType]:
    """``herdctl runs compare``: key metrics, then the config keys that differ."""
    heads = [f"{r.short_id}\n{r.name}" for r in comparison.records]
    metrics = Table(title="key metrics", title_justify="left", header_style="bold")
    metrics.add_column("")
    for head in heads:
        metrics.add_column(head, overflow="fold")
    for label, values in comparison.metrics:
        cells = [_metric_cell(label, v) for v in values]
        metrics.add_row(label, *cells)
    out: list[RenderableType] = [metrics]

    if comparison.differences:
        diffs = Table(title="config differences", title_justify="left", header_style="bold")
        diffs.add_column("key", style="bold", overflow="fold")
        for head in heads:
            diffs.add_column(head, overflow="fold")
        for key, values in comparison.differences:
            diffs.add_row(key, *(Text(format_value(v), style="dim" if v is ABSENT else "") for v in values))
        out.append(diffs)
        out.append(Text(f"{comparison.same} other config keys are equal in all runs", style="dim"))
    else:
        out.append(Text(f"config: identical ({comparison.same} keys)", style="green"))
    for record, error in zip(comparison.records, comparison.config_errors, strict=True):
        if error:
            out.append(Text(f"{record.short_id}: {error}", style="red"))
    return out


def _metric_cell(label: str, value: Any) -> str | Text:
    if label == "status":
        return status_text(value)
    if label == "agent-steps":
        return format_steps(value)
    if label == "agent-steps/s":
        return NONE if value is None else f"{value:,.0f}"
    if label == "wall time":
        return format_duration(value)
    if label.startswith("best effectiveness"):
        return format_effectiveness(value)
    return format_value(value) if value != "" else NONE


def _relative(path: Path, base: Path) -> str:
    try:
        return str(path.relative_to(base))
    except ValueError:
        return str(path)
