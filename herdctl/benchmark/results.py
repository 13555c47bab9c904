"""A benchmark's results store (``results/<name>/``, tracked by git) and the README tables copied from it.

Written by :func:`write_results` from the benchmark's evaluation folders, never by hand::

    results/<name>/
        summary.json   provenance (revision, command, date, machine, the benchmark and the composed
                       configs) and every cell's statistics
        summary.csv    one row per cell (controller, condition, drone count)
        table.md       every cell as Markdown tables, one per condition, with the provenance header
        headline.md    the README's table: the headline condition, mean effectiveness with its interval, and
                       each learned setup against ``compare_with`` scenario by scenario
        aggregate.png  interval estimates per controller and condition (rliable's plot)

The README holds copies of ``headline.md`` between ``<!-- benchmark:<name> -->`` and
``<!-- /benchmark:<name> -->``; :func:`publish` writes them and :func:`readme_differences` is what the test
suite checks, so the README cannot show a table that is not the stored one.
"""

from __future__ import annotations

import csv
import json
import os
import platform
import re
import sys
from collections.abc import Sequence
from datetime import datetime
from pathlib import Path
from typing import Any

from herdctl.benchmark.config import BenchmarkConfig, condition_key
from herdctl.benchmark.plan import BenchmarkPlan, EvalJob
from herdctl.benchmark.stats import cell_stats, paired_gap
from herdctl.benchmark.tables import condition_label, headline_table, markdown_tables
from herdctl.errors import HerdctlError
from herdctl.tracking.atomic import atomic_file, write_atomic
from herdctl.tracking.formats import EPISODES_CSV, SUMMARY_JSON
from herdctl.tracking.git import git_revision

DEFAULT_RESULTS = Path("results")
README = Path("README.md")
_MARKER = re.compile(
    r"(<!-- benchmark:(?P<name>[A-Za-z0-9_.-]+) -->\n)(?P<body>.*?)(<!-- /benchmark:(?P=name) -->)", re.S
)


def _read_rows(folder: Path) -> list[dict[str, str]]:
    path = folder / EPISODES_CSV
    if not path.is_file():
        raise HerdctlError(f"{path} is missing: run the benchmark's evaluations first")
    with open(path, newline="", encoding="utf-8") as fh:
        return list(csv.DictReader(fh))


def _dt(folder: Path) -> float:
    summary = json.loads((folder / SUMMARY_JSON).read_text())
    dt = summary.get("dt")
    if dt is not None:
        return float(dt)
    from herdctl.tracking.run_folder import RunFolder

    cfg = RunFolder.open(folder).load_config()
    return 1.0 / float(cfg.env.control_hz)


Rows = dict[Path, list[dict[str, str]]]  # each evaluation folder's episodes.csv rows


def read_evaluations(plan: BenchmarkPlan) -> Rows:
    """Every evaluation's ``episodes.csv``, read once for the cells, the comparisons and the plot."""
    return {job.folder: _read_rows(job.folder) for job in plan.evals}


def collect(plan: BenchmarkPlan, rows: Rows) -> list[dict[str, Any]]:
    """Every cell's statistics: one record per controller, condition and drone count."""
    groups: dict[tuple[str, str], list[EvalJob]] = {}
    for job in plan.evals:
        groups.setdefault((job.controller, condition_key(job.condition)), []).append(job)
    cells: list[dict[str, Any]] = []
    for (controller, _), jobs in groups.items():
        tables = [rows[job.folder] for job in jobs]
        dt = _dt(jobs[0].folder)
        counts = sorted({int(r["drone_count"]) for table in tables for r in table})
        for count in counts:
            runs = [[r for r in table if int(r["drone_count"]) == count] for table in tables]
            stats = cell_stats(runs, dt)
            cells.append(
                {
                    "controller": controller,
                    "learned": jobs[0].seed is not None,
                    "seeds": [job.seed for job in jobs if job.seed is not None],
                    "condition": dict(jobs[0].condition),
                    "drone_count": count,
                    "stats": stats.as_dict(),
                    "folders": [str(job.folder) for job in jobs],
                }
            )
    return cells


def compare(plan: BenchmarkPlan, rows: Rows) -> list[dict[str, Any]]:
    """Each learned setup against the ``compare_with`` baseline, per condition and drone count, on the
    same scenarios (:func:`herdctl.benchmark.stats.paired_gap`); empty without ``compare_with``."""
    reference = plan.config.compare_with
    if reference is None:
        return []
    comparisons = []
    for condition in plan.config.condition_names():
        key = condition_key(condition)
        base = next(j for j in plan.evals if j.controller == reference and condition_key(j.condition) == key)
        counts = sorted({int(r["drone_count"]) for r in rows[base.folder]})
        for setup in plan.config.setups:
            jobs = [j for j in plan.evals if j.controller == setup and condition_key(j.condition) == key]
            for count in counts:
                learned = [[r for r in rows[j.folder] if int(r["drone_count"]) == count] for j in jobs]
                ref = [r for r in rows[base.folder] if int(r["drone_count"]) == count]
                gap = paired_gap(learned, ref)
                comparisons.append(
                    {
                        "controller": setup,
                        "reference": reference,
                        "condition": dict(condition),
                        "drone_count": count,
                        "gap": gap.as_dict(),
                    }
                )
    return comparisons


def _machine() -> dict[str, Any]:
    cpu = platform.processor() or ""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    memory = None
    try:
        memory = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES") / 2**30
    except (ValueError, OSError, AttributeError):
        pass
    return {
        "host": platform.node(),
        "platform": platform.platform(),
        "cpu": cpu,
        "cores": os.cpu_count(),
        "memory_gib": None if memory is None else round(memory, 1),
        "python": platform.python_version(),
    }


def _training_runs(plan: BenchmarkPlan) -> list[dict[str, Any]]:
    from herdctl.tracking.run_folder import RunFolder

    runs = []
    for job in plan.train:
        run = RunFolder.open(job.folder)
        m = run.manifest
        runs.append(
            {
                "setup": job.setup,
                "seed": job.seed,
                "folder": str(job.folder),
                "git_revision": m.git_revision,
                "git_dirty": m.git_dirty,
                "status": m.status.value,
                "agent_steps": m.timesteps,
                "level": None if m.level is None else m.level + 1,
                "wall_s": m.extra.get("wall_s"),
            }
        )
    return runs


def _evaluation_revisions(manifests: list[Any]) -> list[str]:
    """The git revisions the evaluations ran at (a ``+dirty`` suffix where the tree had changes)."""
    return sorted({f"{m.git_revision}{'+dirty' if m.git_dirty else ''}" for m in manifests})


def _span(manifests: list[Any]) -> dict[str, Any] | None:
    """First start to last end of some runs (``None`` if one has not ended)."""
    if not manifests or any(m.ended_at is None for m in manifests):
        return None
    start = min(datetime.fromisoformat(m.started_at) for m in manifests)
    end = max(datetime.fromisoformat(m.ended_at) for m in manifests)
    return {"started": start.isoformat(), "ended": end.isoformat(), "seconds": (end - start).total_seconds()}


def timeline(train: list[Any], evals: list[Any]) -> dict[str, Any]:
    """How long the benchmark took, from its runs' manifests: the training runs' first start to their last
    end, the same for the evaluations, and for the whole. A benchmark finished in several sittings counts
    the time between them too."""
    return {"training": _span(train), "evaluations": _span(evals), "whole": _span(train + evals)}


def _composed(plan: BenchmarkPlan) -> dict[str, Any]:
    """The composed config of every setup (its first seed's run) and of every evaluation, as run."""
    from omegaconf import OmegaConf

    from herdctl.tracking.run_folder import RunFolder

    setups = {}
    for setup in plan.config.setups:
        job = next(j for j in plan.train if j.setup == setup)
        setups[setup] = OmegaConf.to_container(RunFolder.open(job.folder).load_config(), resolve=True)
    evals = {}
    for job in plan.evals:
        evals[str(job.folder)] = {
            "args": list(job.args),
            "config": OmegaConf.to_container(RunFolder.open(job.folder).load_config(), resolve=True),
        }
    return {"setups": setups, "evaluations": evals}


def provenance(plan: BenchmarkPlan, argv: Sequence[str] | None) -> dict[str, Any]:
    """What the results depend on: revision, command, date, machine, budgets and the training runs."""
    import dataclasses

    from herdctl.tracking.run_folder import RunFolder

    rev = git_revision()
    runs = _training_runs(plan) if plan.train else []
    revisions = sorted({r["git_revision"] for r in runs})
    train = [RunFolder.open(j.folder).manifest for j in plan.train]
    evals = [RunFolder.open(j.folder).manifest for j in plan.evals]
    return {
        "benchmark": plan.config.name,
        "generated_by": "herdctl benchmark",
        "git_revision": rev.revision,
        "git_dirty": rev.dirty,
        "training_revisions": revisions,
        "evaluation_revisions": _evaluation_revisions(evals),
        "timeline": timeline(train, evals),
        "command": list(sys.argv if argv is None else argv),
        "date": datetime.now().astimezone().isoformat(timespec="seconds"),
        "machine": _machine(),
        "definition": json.loads(json.dumps(dataclasses.asdict(plan.config))),
        "budget_scales": plan.budget_scales,
        "training_runs": runs,
    }


def _write_csv(path: Path, cells: list[dict[str, Any]]) -> None:
    fields = [
        "controller",
        "condition",
        "drone_count",
        "runs",
        "episodes",
        "effectiveness_mean",
        "effectiveness_low",
        "effectiveness_high",
        "interval_over",
        "iqm",
        "iqm_low",
        "iqm_high",
        "median",
        "per_run_mean",
        "collisions",
        "collisions_per_run",
        "unsafe_drone_episodes",
        "unsafe_cow_episodes",
        "first_nonzero_s",
        "peak_s",
    ]
    with atomic_file(path, newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=fields)
        writer.writeheader()
        for cell in cells:
            s = cell["stats"]
            writer.writerow(
                {
                    "controller": cell["controller"],
                    "condition": condition_key(cell["condition"]),
                    "drone_count": cell["drone_count"],
                    "runs": s["runs"],
                    "episodes": s["episodes"],
                    "effectiveness_mean": s["effectiveness"]["value"],
                    "effectiveness_low": s["effectiveness"]["low"],
                    "effectiveness_high": s["effectiveness"]["high"],
                    "interval_over": s["interval_over"],
                    "iqm": s["iqm"]["value"],
                    "iqm_low": s["iqm"]["low"],
                    "iqm_high": s["iqm"]["high"],
                    "median": s["median"],
                    "per_run_mean": " ".join(f"{m:.2f}" for m in s["per_run_mean"]),
                    "collisions": s["collisions"],
                    "collisions_per_run": s["collisions_per_run"],
                    "unsafe_drone_episodes": s["unsafe_drone_episodes"],
                    "unsafe_cow_episodes": s["unsafe_cow_episodes"],
                    "first_nonzero_s": s["first_nonzero_s"],
                    "peak_s": s["peak_s"],
                }
            )


def plot_aggregate(plan: BenchmarkPlan, rows: Rows, path: Path) -> None:
    """rliable's interval-estimate plot: per condition, each controller's mean and IQM over every drone
    count and scenario, with the bootstrap interval over training seeds (scenarios for baselines)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from herdctl.benchmark.stats import interval

    conditions = plan.config.condition_names()
    colour = aggregate_colours(plan.config)
    fig, axes = plt.subplots(
        len(conditions),
        2,
        figsize=(9, 0.9 + 0.45 * len(plan.config.controllers) * len(conditions)),
        squeeze=False,
    )
    for row, condition in enumerate(conditions):
        key = condition_key(condition)
        for col, metric in enumerate(("mean", "iqm")):
            ax = axes[row][col]
            names, values, lows, highs = [], [], [], []
            for controller in plan.config.controllers:
                scores = _scores(plan, rows, controller, key)
                if scores is None:
                    continue
                est, _ = interval(scores, metric)
                names.append(controller)
                values.append(est.value)
                lows.append(est.low)
                highs.append(est.high)
            y = np.arange(len(names))
            bars = [colour[n] for n in names]
            ax.barh(y, np.array(highs) - np.array(lows), left=lows, height=0.6, color=bars, alpha=0.6)
            # the estimate in the row's colour, seen even where the interval has no width
            ax.vlines(values, y - 0.3, y + 0.3, colors=bars, linewidth=2.5)
            ax.set_yticks(y, names)
            ax.set_xlim(-2, 102)  # a score of 0 or 100 drawn clear of the frame
            ax.set_xlabel(f"{'Mean' if metric == 'mean' else 'IQM'} final effectiveness (%)")
            ax.set_title(condition_label(condition), fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def aggregate_colours(config: BenchmarkConfig) -> dict[str, str]:
    """Each row's colour in ``aggregate.png``, the report's palette (:func:`herdctl.report.plots.colours`): a
    learned setup takes the learned policy's colour (the second and later setups a shade of it), a baseline
    its controller's."""
    from herdctl.report.eval_data import Label
    from herdctl.report.plots import colours

    setups = set(config.setups)
    return colours(
        [Label(name, "rl" if name in setups else name, i) for i, name in enumerate(config.controllers)]
    )


def _scores(plan: BenchmarkPlan, rows: Rows, controller: str, key: str):
    """``(runs, episodes x drone counts)`` final effectiveness of a controller under a condition."""
    import numpy as np

    jobs = [j for j in plan.evals if j.controller == controller and condition_key(j.condition) == key]
    if not jobs:
        return None
    runs = [sorted(rows[j.folder], key=lambda r: (int(r["drone_count"]), int(r["episode"]))) for j in jobs]
    return np.array([[float(r["final_effectiveness"]) for r in run] for run in runs])


def write_results(plan: BenchmarkPlan, out: Path, argv: Sequence[str] | None = None) -> Path:
    """Write ``results/<name>/`` from the benchmark's evaluation folders; returns the folder."""
    rows = read_evaluations(plan)
    cells = collect(plan, rows)
    comparisons = compare(plan, rows)
    prov = provenance(plan, argv)
    out.mkdir(parents=True, exist_ok=True)
    summary = {"provenance": prov, "configs": _composed(plan), "cells": cells, "comparisons": comparisons}
    write_atomic(out / "summary.json", json.dumps(summary, indent=2, default=str) + "\n")
    _write_csv(out / "summary.csv", cells)
    write_atomic(out / "table.md", markdown_tables(cells, plan, prov, comparisons))
    write_atomic(out / "headline.md", headline_table(cells, plan, prov, comparisons))
    plot_aggregate(plan, rows, out / "aggregate.png")
    return out


# -- the README ----------------------------------------------------------------------------------------
def readme_sections(text: str) -> dict[str, str]:
    """The benchmark tables a README holds, name -> the text between its markers."""
    return {m.group("name"): m.group("body") for m in _MARKER.finditer(text)}


def readme_differences(readme: Path = README, results: Path = DEFAULT_RESULTS) -> list[str]:
    """One line per README benchmark table that is not the stored ``headline.md`` (empty: they agree)."""
    problems = []
    for name, body in readme_sections(readme.read_text(encoding="utf-8")).items():
        stored = results / name / "headline.md"
        if not stored.is_file():
            problems.append(f"README shows benchmark {name!r}, but {stored} does not exist")
        elif stored.read_text(encoding="utf-8") != body:
            problems.append(
                f"README's {name!r} table differs from {stored}: run herdctl benchmark {name} --publish"
            )
    return problems


def publish(name: str, readme: Path = README, results: Path = DEFAULT_RESULTS) -> bool:
    """Copy ``results/<name>/headline.md`` into the README between its markers; True if it changed."""
    stored = results / name / "headline.md"
    if not stored.is_file():
        raise HerdctlError(f"{stored} does not exist: run herdctl benchmark {name} first")
    text = readme.read_text(encoding="utf-8")
    if name not in readme_sections(text):
        raise HerdctlError(
            f"{readme} has no <!-- benchmark:{name} --> ... <!-- /benchmark:{name} --> section to fill"
        )
    table = stored.read_text(encoding="utf-8")
    new = _MARKER.sub(
        lambda m: m.group(1) + table + m.group(4) if m.group("name") == name else m.group(0), text
    )
    if new == text:
        return False
    write_atomic(readme, new)
    return True
