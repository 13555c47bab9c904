"""The report's tables and its sections in reading order, from the numbers of
:func:`~herdctl.report.compute.compute_report`."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from herdctl.report import episode_data as ep
from herdctl.report import eval_data as ev
from herdctl.report.compute import ReportData
from herdctl.report.document import Section, Table, fmt
from herdctl.report.inputs import Inputs
from herdctl.report.logs import LogFile
from herdctl.report.stats import CONFIDENCE
from herdctl.report.train_data import (
    TimeToQuality,
    last_finite,
)
from herdctl.tracking.formats import EVAL_SCORES as SCORES


def input_table(inputs: Inputs) -> Table:
    """What was read: each run and evaluation folder with what it held."""
    rows = []
    for run in inputs.runs:
        complete = all(log.complete for log in run.logs)
        rows.append(
            (
                str(run.path),
                "train",
                run.manifest.status.value,
                f"{len(run.records)} updates, {len(run.logs)} log(s)",
                "yes" if complete else "no",
            )
        )
    for s in inputs.evals:
        status = s.manifest.status.value if s.manifest else "-"
        complete = "-" if s.log is None else ("yes" if s.log.complete else "no")
        rows.append(
            (str(s.path), "eval", status, f"{len(s.table)} episodes, {len(s.series)} series", complete)
        )
    return Table("Inputs", ("folder", "kind", "status", "read", "logs complete"), tuple(rows))


def incomplete_table(logs: Sequence[LogFile]) -> Table:
    """The MCAP files cut short and what was recovered."""
    rows = tuple((str(log.path), str(log.messages), log.problem or "") for log in logs)
    return Table(
        "Incomplete MCAP files (read up to their last whole chunk)",
        ("file", "messages recovered", "problem"),
        rows,
        "the report shows what these files held before they were cut",
    )


def training_table(data: ReportData) -> Table:
    """Per run: status, attempts, updates, agent-steps, level reached, last success rate and effectiveness."""
    rows = []
    for run, curve in data.run_curves:
        level = curve.levels[-1] if curve.levels else None
        rows.append(
            (
                run.name,
                run.group,
                run.manifest.status.value,
                str(run.manifest.attempts),
                str(curve.steps.size),
                f"{int(curve.steps[-1]):,}" if curve.steps.size else "-",
                f"{level.level} {level.name}" if level else "-",
                fmt(last_finite(curve.values["success_rate"]), 2),
                fmt(last_finite(curve.values["effectiveness"])),
            )
        )
    return Table(
        "Training runs",
        (
            "run",
            "group",
            "status",
            "attempts",
            "updates",
            "agent-steps",
            "level reached",
            "success rate",
            "effectiveness",
        ),
        tuple(rows),
        "success rate and effectiveness (%) at the last update that logged them; a group is a config's seeds",
    )


def quality_table(curves: Sequence[TimeToQuality]) -> Table:
    """Per run with periodic evaluations: how many, the best point (what ``best.zip`` holds) and the last."""
    rows = []
    for q in curves:
        best = q.best
        last = len(q.steps) - 1

        rows.append(
            (
                q.run,
                f"{q.drone_count}",
                f"{len(q.steps)} x {q.episodes}, {q.split} seed {q.seed}, shield {q.shield}",
                *_quality_point(q, best),
                *_quality_point(q, last),
                f"{int(np.nansum(q.collisions))}",
            )
        )
    return Table(
        "Time to quality (periodic evaluation during training)",
        (
            "run",
            "drones",
            "evaluations x episodes",
            "best %",
            "at agent-steps",
            "at wall s",
            "last %",
            "at agent-steps",
            "at wall s",
            "collisions",
        ),
        tuple(rows),
        f"{_score_labels(curves)} of the actor's mean action on the same dev-split scenarios at every point "
        "(train.eval); wall s: training wall seconds since the run started, summed over attempts, "
        "evaluations included; best: what checkpoints/best.zip holds",
    )


def _score_labels(curves: Sequence[TimeToQuality]) -> str:
    """What the curves' % are, e.g. ``mean final effectiveness`` (each run's own score, named per run when
    they differ)."""
    names = {q.run: SCORES.get(q.score_name, q.score_name) for q in curves}
    if len(set(names.values())) <= 1:
        return next(iter(names.values()), SCORES["effectiveness"])
    return "; ".join(f"{run}: {label}" for run, label in names.items())


def _quality_point(q: TimeToQuality, i: int | None) -> tuple[str, str, str]:
    """Score, agent-steps and wall seconds of evaluation ``i``."""
    if i is None:
        return "-", "-", "-"
    return fmt(float(q.score[i])), f"{int(q.steps[i]):,}", fmt(float(q.wall_s[i]), 0)


def effectiveness_table(boxes: Sequence[ev.BoxGroup]) -> Table:
    """Figure 3's numbers."""
    rows = tuple(
        (
            b.label,
            str(b.drone_count),
            str(b.stats.n),
            fmt(b.stats.mean),
            fmt(b.stats.median),
            fmt(b.stats.q1),
            fmt(b.stats.q3),
        )
        for b in boxes
    )
    return Table(
        "Final effectiveness (%) per drone count (Figure 3)",
        ("controller", "drones", "episodes", "mean", "median", "q1", "q3"),
        rows,
        "final effectiveness: the score at the episode's last step, 0 after a collision",
    )


def timing_table(rows: Sequence[ev.TimingRow]) -> Table:
    """Figure 4's numbers, in control steps and in seconds (what the figure draws)."""
    out = []
    for r in rows:
        gap = (
            None
            if r.first_nonzero_mean is None or r.peak_mean is None
            else r.peak_mean - r.first_nonzero_mean
        )
        out.append(
            (
                r.label,
                "all" if r.drone_count is None else str(r.drone_count),
                str(r.episodes),
                str(r.scored),
                fmt(r.first_nonzero_mean),
                fmt(r.peak_mean),
                fmt(gap),
                fmt(r.seconds(r.first_nonzero_mean), 2),
                fmt(r.seconds(r.peak_mean), 2),
                fmt(r.seconds(gap), 2),
            )
        )
    return Table(
        "Mean time of the first non-zero and of the peak score (Figure 4)",
        (
            "controller",
            "drones",
            "episodes",
            "scored",
            "first non-zero (steps)",
            "peak (steps)",
            "peak - first (steps)",
            "first non-zero (s)",
            "peak (s)",
            "peak - first (s)",
        ),
        tuple(out),
        "means over the episodes that ever scored above zero ('scored'); seconds: control steps x the "
        "episodes' seconds per step; paper at 8 drones: RL about 90 steps from first score to peak, CBF "
        "about 105",
    )


def collision_table(rows: Sequence[ev.CollisionRow], labels: Sequence[str]) -> Table:
    """Collision-ended episodes per drone count and label, next to the paper's figure."""
    counts = sorted({r.drone_count for r in rows})
    cell = {(r.drone_count, r.label): r for r in rows}
    out = []
    for count in counts:
        cells = []
        for label in labels:
            r = cell.get((count, label))
            cells.append(
                "-" if r is None else f"{r.collisions}/{r.episodes} ({100 * r.collisions / r.episodes:.0f}%)"
            )
        out.append((str(count), *cells, ev.paper_collisions(count)))
    return Table(
        "Episodes ended by a drone-drone collision",
        ("drones", *labels, "paper"),
        tuple(out),
        "paper: 29 of 100 RL episodes at 8 drones ended in a collision; CBF never entered an unsafe state",
    )


def comparison_table(rows: Sequence[ev.ComparisonRow]) -> Table:
    """All drone counts pooled, per label and per controller over several folders."""
    out = tuple(
        (
            r.label,
            str(r.folders),
            str(r.episodes),
            fmt(r.effectiveness.mean) + ("" if r.spread is None else f" ± {fmt(r.spread)}"),
            fmt(r.effectiveness.median),
            f"{fmt(r.effectiveness.q1)}-{fmt(r.effectiveness.q3)}",
            f"{100 * r.collision_rate:.0f}%",
            fmt(r.first_nonzero_mean),
            fmt(r.peak_mean),
            fmt(r.convergence_median),
        )
        for r in rows
    )
    return Table(
        "Comparison, all drone counts",
        (
            "controller",
            "folders",
            "episodes",
            "mean eff.",
            "median",
            "IQR",
            "collisions",
            "first non-zero",
            "peak",
            "convergence",
        ),
        out,
        "±: standard deviation of the folders' means (seeds); steps are control steps; convergence: "
        "median step",
    )


def paired_table(rows: Sequence[ev.PairedDifference]) -> Table:
    """Paired differences with their bootstrap intervals."""
    out = []
    for r in rows:
        scale, unit = (100.0, " pp") if r.metric == "collided" else (1.0, "")
        out.append(
            (
                f"{r.a} - {r.b}",
                r.metric,
                "all" if r.drone_count is None else str(r.drone_count),
                str(r.ci.n),
                fmt(scale * r.ci.mean, 2) + unit,
                f"[{fmt(scale * r.ci.low, 2)}, {fmt(scale * r.ci.high, 2)}]",
            )
        )
    confidence = rows[0].ci.confidence if rows else CONFIDENCE
    return Table(
        "Paired differences on the same scenarios",
        ("pair", "metric", "drones", "pairs", "mean difference", f"{100 * confidence:.0f}% bootstrap CI"),
        tuple(out),
        "episodes matched on drone count and scenario id; percentile bootstrap of the mean, seeded; collided "
        "in percentage points of episodes",
    )


def drive_table(groups: Sequence[ep.DriveGroup]) -> Table:
    """The drive task's outcomes per controller and drone count (from the episodes' goal records)."""
    rows = []
    for g in groups:
        r = g.records
        t90 = [x["goal_time_90_s"] for x in r if x["goal_time_90_s"] >= 0]
        rows.append(
            (
                g.controller,
                str(g.drone_count),
                str(r[0].get("herd_size", "")),
                str(len(r)),
                f"{100 * np.mean([x['goal_time_80_s'] >= 0 for x in r]):.0f}",
                f"{100 * np.mean([x['goal_time_90_s'] >= 0 for x in r]):.0f}",
                f"{100 * np.mean([x['goal_fraction_final'] for x in r]):.1f}",
                f"{np.median(t90):.1f}" if t90 else "-",
                f"{np.mean([x['stray_cows'] for x in r]):.2f}",
                f"{max(x['max_cow_speed'] for x in r):.2f}",
            )
        )
    return Table(
        "Drive: the herd into the paddock",
        (
            "controller",
            "drones",
            "cows",
            "episodes",
            "episodes >= 80 % in (%)",
            "episodes >= 90 % in (%)",
            "in at the end (%)",
            "median time to 90 % (s)",
            "cows lost (mean)",
            "peak cow speed (m/s)",
        ),
        tuple(rows),
        "within each episode's length; cows lost: outside the herd's largest group and the paddock at the "
        "end; "
        "peak cow speed: the fastest any cow ran (a stress proxy)",
    )


def herd_size_table(data: ReportData) -> Table | None:
    """The herd-size generalisation table (issue 16): every evaluation's summary row per controller, herd
    size and drone count, where the evaluations cover more than one herd size (``eval.herd_sizes``, or
    folders of different ``env.cattle.count``); None otherwise."""
    rows = [r for source in data.inputs.evals for r in source.summary if "herd_size" in r]
    if len({r["herd_size"] for r in rows}) < 2:
        return None
    drive = any("goal_80_rate" in r for r in rows)
    out = []
    for r in sorted(rows, key=lambda r: (r["controller"], r["herd_size"], r["drone_count"])):
        cells = [r["controller"], str(r["herd_size"]), str(r["drone_count"]), str(r["episodes"])]
        cells.append(f"{r['effectiveness_mean']:.1f}")
        if drive:
            cells.append(f"{100 * r['goal_80_rate']:.0f}" if "goal_80_rate" in r else "-")
        cells += [str(r["collisions"]), f"{r.get('stray_cows_mean', float('nan')):.2f}"]
        out.append(tuple(cells))
    columns = ["controller", "cows", "drones", "episodes", "effectiveness (%)"]
    columns += ["episodes >= 80 % in (%)"] if drive else []
    columns += ["collisions", "cows lost (mean)"]
    return Table(
        "Herd size: generalisation",
        tuple(columns),
        tuple(out),
        "from each evaluation's summary.json; effectiveness: mean final winding-number score; cows lost: "
        "outside the herd's largest group (and any paddock) at the end",
    )


def report_sections(data: ReportData, figures: dict[str, Path]) -> list[Section]:
    """The report's sections in reading order."""
    sections = [Section("Inputs", tables=(input_table(data.inputs),))]
    if data.incomplete:
        sections.append(
            Section(
                "Recovered from incomplete files",
                "These MCAP files were cut short (their writer was killed); everything up to the last whole "
                "chunk was read.",
                tables=(incomplete_table(data.incomplete),),
            )
        )
    if data.notes:
        sections.append(Section("Notes", items=tuple(data.notes)))
    labels = [lab.label for lab in data.labels]
    if data.inputs.evals:
        sections.append(
            Section(
                "Figure 3: effectiveness",
                figure=figures.get("fig3"),
                tables=(effectiveness_table(data.boxes),),
            )
        )
        sections.append(
            Section(
                "Figure 4: time to first and peak score",
                figure=figures.get("fig4"),
                tables=(timing_table(data.timing),),
            )
        )
        shown = data.episode_figure.title if data.episode_figure else "none"
        sections.append(
            Section(
                "Figure 5: one episode",
                f"Shown: {shown}. Top: the drones (in their controller's colour) and cattle (brown) "
                "over four consecutive segments, positions in metres. Bottom: this episode (solid) over "
                "the median and quartiles (dotted, shaded) of all episodes of its controller and drone "
                "count, against the episode's time in seconds; convergence: control steps until the "
                "centroid distance settles.",
                figure=figures.get("fig5"),
            )
        )
        sections.append(Section("Safety", tables=(collision_table(data.collisions, labels),)))
        sizes = herd_size_table(data)
        if sizes is not None:
            sections.append(Section("Herd size", tables=(sizes,)))
        if data.drive:
            sections.append(
                Section(
                    "Drive: paths to the paddock and fraction in it",
                    "task=drive. Left: every episode's herd-centroid path, turned so that the herd starts at "
                    "the origin and its paddock (dashed) lies on the +x axis. Right: the share of the herd "
                    "inside the paddock over time, median and quartiles over the episodes.",
                    figure=figures.get("drive"),
                    tables=(drive_table(data.drive),),
                )
            )
        if len(data.labels) > 1:
            tables = [comparison_table(data.comparison)]
            if data.paired:
                tables.append(paired_table(data.paired))
            sections.append(Section("Comparison", tables=tuple(tables)))
    if data.inputs.runs:
        sections.append(
            Section(
                "Learning curves",
                "Per logged PPO update, over agent-steps (one agent-step: one drone's control step). Each "
                "curve is smoothed by a trailing mean over the number of logged updates the figure's "
                "title names, the raw values faint behind it; several seeds of one config: the mean of "
                "their smoothed curves and ± one standard deviation. Dashed lines, marked L<n>: where the "
                "runs entered curriculum level n (mean over seeds). Episode return: the reward each drone "
                "summed over its episode (the environment's, before return normalisation), mean over the "
                "episodes that ended since the last logged update; collision rate: the share of those "
                "episodes ended by a drone-drone collision. The last panel: every reward term the first "
                "run logged (unweighted, mean per agent-step).",
                figure=figures.get("learning_curves"),
                tables=(training_table(data),),
            )
        )
        if data.quality:
            sections.append(
                Section(
                    "Time to quality",
                    "Mean final effectiveness of each periodic evaluation during training (train.eval: the "
                    "same dev-split scenarios, eval seed and shield at every point) against agent-steps "
                    "and training wall time; the marker is the best point (best.zip).",
                    figure=figures.get("time_to_quality"),
                    tables=(quality_table(data.quality),),
                )
            )
        if "train_episode" in figures:
            sections.append(
                Section(
                    "Sampled training episode", data.train_segments_title, figure=figures["train_episode"]
                )
            )
    return sections
