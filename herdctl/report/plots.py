"""Drawing the report's figures with matplotlib: each figure on its own Agg canvas, no pyplot, so nothing
global changes (an interactive session's backend is left alone).

Each ``plot_*`` function draws one figure from the data that :mod:`herdctl.report.eval_data` and
:mod:`herdctl.report.train_data` compute, and returns it; :func:`save_png` writes it. Nothing here computes
a number that a table or test relies on.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from herdctl.report.eval_data import (
    PAPER_FOCUS_DRONES,
    BoxGroup,
    DriveGroup,
    EpisodeFigure,
    TimingRow,
    TrajectorySegments,
)
from herdctl.report.train_data import CURVE_METRICS, CurveGroup, TimeToQuality, mean_level_starts

DPI = 100
DRONE_COLOUR = "#2ca02c"  # the paper draws drones green
COW_COLOUR = "#d62728"  # and cattle red
_PALETTE = ("#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f", "#bcbd22")


def new_figure(width: float, height: float) -> Figure:
    """A figure of ``width`` x ``height`` inches drawn by the Agg renderer."""
    fig = Figure(figsize=(width, height))
    FigureCanvasAgg(fig)
    return fig


def colours(labels: Sequence[str]) -> dict[str, str]:
    """A colour per label, the same in every figure of a report."""
    return {label: _PALETTE[i % len(_PALETTE)] for i, label in enumerate(labels)}


def save_png(fig: Figure, path: Path) -> Path:
    """Write ``fig`` as a PNG and return the path."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=DPI, format="png", bbox_inches="tight")
    return path


# -- Figure 3 --------------------------------------------------------------------------------------------


def plot_effectiveness_boxes(boxes: Sequence[BoxGroup], labels: Sequence[str]) -> Figure:
    """Paper Figure 3: per drone count, one box per label of the final effectiveness (mean as a marker)."""
    colour = colours(labels)
    counts = sorted({b.drone_count for b in boxes})
    width = 0.8 / max(len(labels), 1)
    fig = new_figure(max(6.0, 0.8 * len(counts) * max(1, len(labels))), 4.2)
    ax = fig.add_subplot()
    for b in boxes:
        k = labels.index(b.label)
        x = counts.index(b.drone_count) + (k - (len(labels) - 1) / 2) * width
        parts = ax.boxplot(
            [b.values],
            positions=[x],
            widths=width * 0.85,
            patch_artist=True,
            showmeans=True,
            manage_ticks=False,
        )
        for patch in parts["boxes"]:
            patch.set_facecolor(colour[b.label])
            patch.set_alpha(0.55)
    ax.set_xticks(range(len(counts)), [str(c) for c in counts])
    ax.set_xlabel("drones")
    ax.set_ylabel("final effectiveness (%)")
    ax.set_ylim(-5, 105)
    ax.set_title("Effectiveness per drone count (box: quartiles, line: median, triangle: mean)")
    _legend(ax, labels, colour)
    return fig


def _legend(ax: Axes, labels: Sequence[str], colour: Mapping[str, str]) -> None:
    from matplotlib.patches import Patch

    ax.legend(handles=[Patch(color=colour[lab], alpha=0.7, label=lab) for lab in labels], fontsize=8)


# -- Figure 4 --------------------------------------------------------------------------------------------


def plot_timing(rows: Sequence[TimingRow], labels: Sequence[str], focus: int = PAPER_FOCUS_DRONES) -> Figure:
    """Paper Figure 4: mean steps of the first non-zero and of the peak score; left at ``focus`` drones
    (the paper's 8), right for every drone count."""
    colour = colours(labels)
    fig = new_figure(11, 4)
    left, right = fig.subplots(1, 2)
    at = {r.label: r for r in rows if r.drone_count == focus}
    width = 0.8 / max(len(labels), 1)
    for k, label in enumerate(labels):
        r = at.get(label)
        if r is None:
            continue
        values = [np.nan if v is None else v for v in (r.first_nonzero_mean, r.peak_mean)]
        left.bar(
            np.arange(2) + (k - (len(labels) - 1) / 2) * width,
            values,
            width * 0.9,
            color=colour[label],
            label=label,
        )
    left.set_xticks([0, 1], ["first non-zero score", "peak score"])
    left.set_ylabel("mean step")
    left.set_title(f"{focus} drones" if at else f"{focus} drones: not evaluated")
    if at:
        left.legend(fontsize=8)
    for label in labels:
        mine = [r for r in rows if r.label == label and r.drone_count is not None]
        x = [r.drone_count for r in mine]
        right.plot(
            x,
            [np.nan if r.first_nonzero_mean is None else r.first_nonzero_mean for r in mine],
            "o-",
            color=colour[label],
            label=f"{label}: first non-zero",
        )
        right.plot(
            x,
            [np.nan if r.peak_mean is None else r.peak_mean for r in mine],
            "s--",
            color=colour[label],
            label=f"{label}: peak",
        )
    right.set_xlabel("drones")
    right.set_ylabel("mean step")
    right.set_title("All drone counts")
    right.legend(fontsize=7)
    return fig


# -- Figure 5 --------------------------------------------------------------------------------------------


def draw_segments(axes: Sequence[Axes], segments: TrajectorySegments) -> None:
    """Figure 5 (a-d): each segment's paths, with the drones and cows at its end as markers."""
    f = segments.frames
    pts = np.concatenate([f.drones.reshape(-1, 2), f.cows.reshape(-1, 2)])
    lo, hi = pts.min(0) - 1.0, pts.max(0) + 1.0
    digits = 0 if f.times[-1] >= 20 else 1
    for k, (ax, (a, b)) in enumerate(zip(axes, segments.bounds, strict=True)):
        d, c = f.drones[a : b + 1], f.cows[a : b + 1]
        for j in range(d.shape[1]):
            ax.plot(d[:, j, 0], d[:, j, 1], color=DRONE_COLOUR, lw=0.8, alpha=0.6)
        for j in range(c.shape[1]):
            ax.plot(c[:, j, 0], c[:, j, 1], color=COW_COLOUR, lw=0.6, alpha=0.4)
        ax.scatter(d[-1, :, 0], d[-1, :, 1], s=22, marker="s", color=DRONE_COLOUR, label="drones")
        ax.scatter(c[-1, :, 0], c[-1, :, 1], s=14, color=COW_COLOUR, label="cattle")
        ax.set_xlim(lo[0], hi[0])
        ax.set_ylim(lo[1], hi[1])
        ax.set_aspect("equal")
        ax.set_title(
            f"({'abcd'[k] if k < 4 else k}) {f.times[a]:.{digits}f}-{f.times[b]:.{digits}f} s", fontsize=9
        )
        ax.tick_params(labelsize=7)
    axes[0].legend(fontsize=7, loc="upper left")


def plot_trajectory(segments: TrajectorySegments, title: str) -> Figure:
    """An episode's trajectory panel alone (a sampled training episode)."""
    fig = new_figure(3.2 * len(segments.bounds), 3.4)
    axes = fig.subplots(1, len(segments.bounds))
    draw_segments(np.atleast_1d(axes), segments)
    fig.suptitle(title, fontsize=10)
    return fig


def _series_axis(
    ax: Axes, p: EpisodeFigure, names: Sequence[tuple[str, str, str]], title: str, ylabel: str
) -> None:
    scale = p.sample_to_step or 1.0
    for name, label, colour in names:
        band = p.bands.get(name)
        if band is not None and band.time.size:
            ax.fill_between(band.time * scale, band.q1, band.q3, color=colour, alpha=0.15, lw=0)
            ax.plot(
                band.time * scale,
                band.median,
                color=colour,
                lw=0.8,
                ls=":",
                label=f"{label}: median of {band.episodes}",
            )
        if p.episode is not None and name in p.episode:
            v = p.episode[name]
            ax.plot(np.arange(v.size) * p.dt * scale, v, color=colour, lw=1.4, label=f"{label}: this episode")
    ax.set_title(title, fontsize=9)
    ax.set_xlabel("step" if p.sample_to_step else "time (s)", fontsize=8)
    ax.set_ylabel(ylabel, fontsize=8)
    ax.tick_params(labelsize=7)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=6)
    else:
        ax.text(0.5, 0.5, "no series recorded", transform=ax.transAxes, ha="center", fontsize=8, color="0.4")


def plot_episode(p: EpisodeFigure) -> Figure:
    """Paper Figure 5: (a-d) trajectories over four segments, (e) centroid distance, (f) distribution
    ranges, (g) drone evenness, (h) convergence steps per label."""
    top = p.segments is not None
    fig = new_figure(14, 7.2 if top else 3.8)
    grid = fig.subplots(2 if top else 1, 4, squeeze=False)
    if top:
        draw_segments(grid[0], p.segments)  # type: ignore[arg-type]
    e, f, g, h = grid[-1]
    _series_axis(e, p, [("centroid_distance", "centroid distance", "#1f77b4")], "(e) centroid distance", "m")
    _series_axis(
        f,
        p,
        [("drone_range", "drones", DRONE_COLOUR), ("cattle_range", "cattle", COW_COLOUR)],
        "(f) distribution range",
        "m",
    )
    _series_axis(g, p, [("evenness", "evenness", "#9467bd")], "(g) drone evenness", "variance (m²)")
    labels = [lab for lab in p.labels if p.convergence.get(lab) is not None and p.convergence[lab].size]
    if labels:
        h.boxplot([p.convergence[lab] for lab in labels], tick_labels=labels, showmeans=True)
        h.tick_params(axis="x", labelrotation=20, labelsize=7)
    h.set_title("(h) centroid convergence (all counts)", fontsize=9)
    h.set_ylabel("step", fontsize=8)
    fig.suptitle(p.title, fontsize=10)
    return fig


# -- learning curves -------------------------------------------------------------------------------------


def plot_learning_curves(groups: Sequence[CurveGroup], metrics: Sequence[str] = CURVE_METRICS) -> Figure:
    """Each metric over agent-steps; several runs of a group as mean +- one standard deviation; dashed
    lines where the (first) group entered each curriculum level, mean over its runs."""
    cols = 3
    rows = -(-len(metrics) // cols)
    fig = new_figure(5 * cols, 3.2 * rows)
    axes = np.atleast_1d(fig.subplots(rows, cols)).ravel()
    colour = colours([g.name for g in groups])
    starts = mean_level_starts(groups[0].curves) if groups else []
    for ax, metric in zip(axes, metrics, strict=False):
        for g in groups:
            c = colour[g.name]
            if len(g.curves) == 1:
                curve = g.curves[0]
                v = curve.values[metric]
                ok = np.isfinite(v)
                ax.plot(curve.steps[ok], v[ok], color=c, lw=1.0, label=g.name)
            else:
                band = g.bands[metric]
                ax.fill_between(
                    band.steps, band.mean - band.std, band.mean + band.std, color=c, alpha=0.2, lw=0
                )
                ax.plot(band.steps, band.mean, color=c, lw=1.2, label=f"{g.name}: mean ± sd")
        for _, _, step in starts[1:]:
            ax.axvline(step, color="0.5", ls="--", lw=0.7)
        ax.set_title(metric, fontsize=9)
        ax.set_xlabel("agent-steps", fontsize=8)
        ax.tick_params(labelsize=7)
    if starts:
        top = axes[0]
        for _, name, step in starts:
            top.annotate(
                name,
                (step, 1.0),
                xycoords=("data", "axes fraction"),
                fontsize=6,
                rotation=90,
                va="top",
                ha="left",
            )
    for ax in axes[len(metrics) :]:
        ax.set_visible(False)
    axes[0].legend(fontsize=7, loc="lower right")
    fig.tight_layout()
    return fig


def plot_time_to_quality(curves: Sequence[TimeToQuality]) -> Figure:
    """Each run's periodic evaluations: effectiveness at its drone count against agent-steps (left) and
    training wall time (right); a marker at the best point."""
    fig = new_figure(10, 3.4)
    left, right = fig.subplots(1, 2)
    colour = colours([q.run for q in curves])
    for q in curves:
        c = colour[q.run]
        for ax, x in ((left, q.steps), (right, q.wall_s / 60.0)):
            ax.plot(
                x,
                q.effectiveness,
                color=c,
                lw=1.0,
                marker=".",
                ms=3,
                label=f"{q.run} ({q.drone_count} drones)",
            )
            if q.best is not None:
                ax.plot(x[q.best], q.effectiveness[q.best], color=c, marker="*", ms=9, ls="none")
    for ax, label in ((left, "agent-steps"), (right, "training wall time, min")):
        ax.set_xlabel(label, fontsize=8)
        ax.set_ylabel("mean final effectiveness, %", fontsize=8)
        ax.set_ylim(-2, 102)
        ax.tick_params(labelsize=7)
    left.set_title("effectiveness against agent-steps (dev split)", fontsize=9)
    right.set_title("effectiveness against wall time", fontsize=9)
    left.legend(fontsize=7, loc="lower right")
    fig.tight_layout()
    return fig


def plot_drive(groups: Sequence[DriveGroup]) -> Figure:
    """The drive task (task=drive): left, the herd centroid's path of every episode in its goal frame (the
    herd starts at the origin, the paddock, drawn, lies on the +x axis); right, the share of the herd in the
    paddock over time, median and quartiles over episodes, per controller and drone count."""
    from matplotlib.patches import Circle

    fig = new_figure(11.0, 4.2)
    paths_ax, frac_ax = fig.subplots(1, 2)
    names = [f"{g.controller}, {g.drone_count} drones" for g in groups]
    colour = colours(names)
    for name, g in zip(names, groups, strict=True):
        for i, path in enumerate(g.paths):
            paths_ax.plot(
                path[:, 0], path[:, 1], color=colour[name], lw=0.8, alpha=0.6, label=name if i == 0 else None
            )
        band = g.fraction
        frac_ax.plot(band.time, 100 * band.median, color=colour[name], label=f"{name} ({band.episodes} ep.)")
        frac_ax.fill_between(band.time, 100 * band.q1, 100 * band.q3, color=colour[name], alpha=0.2, lw=0)
    if groups:
        paths_ax.add_patch(
            Circle((groups[0].distance, 0.0), groups[0].radius, fill=False, ls="--", color="k")
        )
    paths_ax.plot([0.0], [0.0], "ko", ms=4)
    paths_ax.set_aspect("equal", adjustable="datalim")
    paths_ax.set_xlabel("towards the paddock (m)")
    paths_ax.set_ylabel("across (m)")
    paths_ax.set_title("herd centroid paths (start at 0, paddock dashed)")
    paths_ax.legend(fontsize=7, loc="best")
    frac_ax.set_xlabel("time (s)")
    frac_ax.set_ylabel("herd in the paddock (%)")
    frac_ax.set_ylim(-2, 102)
    frac_ax.axhline(80, color="grey", lw=0.6, ls=":")
    frac_ax.axhline(90, color="grey", lw=0.6, ls=":")
    frac_ax.set_title("fraction in the paddock (median, quartiles)")
    frac_ax.legend(fontsize=7, loc="best")
    fig.tight_layout()
    return fig
