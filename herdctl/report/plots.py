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
from matplotlib.colors import to_hex, to_rgb
from matplotlib.figure import Figure

from herdctl.report.episode_data import DriveGroup, EpisodeFigure, TrajectorySegments
from herdctl.report.eval_data import PAPER_FOCUS_DRONES, BoxGroup, Label, TimingRow, timing_gaps
from herdctl.tracking.palette import COW_COLOUR, INK_COLOUR, controller_colour

DPI = 100
LEARNED = "rl"  # the controller whose colour training runs take
# Line styles that tell apart several runs or folders of one controller (which share its colour's hue).
_STYLES = ("-", "--", ":", "-.")


def new_figure(width: float, height: float) -> Figure:
    """A figure of ``width`` x ``height`` inches drawn by the Agg renderer."""
    fig = Figure(figsize=(width, height))
    FigureCanvasAgg(fig)
    return fig


def shade(colour: str, k: int) -> str:
    """The ``k``-th shade of ``colour``: itself for 0, then alternately lighter and darker (the same hue), for
    several folders or runs of one controller."""
    if k == 0:
        return colour
    amount = 0.3 * ((k + 1) // 2)
    rgb = np.array(to_rgb(colour))
    towards = np.ones(3) if k % 2 else np.zeros(3)
    return to_hex(rgb + (towards - rgb) * min(amount, 0.8))


def colours(labels: Sequence[Label]) -> dict[str, str]:
    """A colour per label: its controller's (:func:`herdctl.tracking.palette.controller_colour`), the second
    and later folders of one controller in shades of it; the same in every figure of a report."""
    seen: dict[str, int] = {}
    out = {}
    for lab in labels:
        k = seen.get(lab.controller, 0)
        seen[lab.controller] = k + 1
        out[lab.label] = shade(controller_colour(lab.controller), k)
    return out


def run_colours(names: Sequence[str]) -> dict[str, tuple[str, str]]:
    """Per training run (or group of seeds): a shade of the learned controller's colour and a line style."""
    return {
        name: (shade(controller_colour(LEARNED), i), _STYLES[i % len(_STYLES)])
        for i, name in enumerate(names)
    }


def save_png(fig: Figure, path: Path) -> Path:
    """Write ``fig`` as a PNG and return the path."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=DPI, format="png", bbox_inches="tight")
    return path


def _darker(colour: str) -> str:
    return to_hex(np.array(to_rgb(colour)) * 0.55)


# -- Figure 3 --------------------------------------------------------------------------------------------


def plot_effectiveness_boxes(boxes: Sequence[BoxGroup], labels: Sequence[Label]) -> Figure:
    """Paper Figure 3: per drone count, one box per label of the final effectiveness, every episode as a dot
    over it. Box, median, mean and dots all take the label's colour (the median and mean a darker shade of
    it), so that a box collapsed to one value still reads as its controller."""
    colour = colours(labels)
    names = [lab.label for lab in labels]
    counts = sorted({b.drone_count for b in boxes})
    width = 0.8 / max(len(names), 1)
    fig = new_figure(max(6.0, 0.8 * len(counts) * max(1, len(names))), 4.2)
    ax = fig.add_subplot()
    for b in boxes:
        k = names.index(b.label)
        c, dark = colour[b.label], _darker(colour[b.label])
        x = counts.index(b.drone_count) + (k - (len(names) - 1) / 2) * width
        parts = ax.boxplot(
            [b.values],
            positions=[x],
            widths=width * 0.85,
            patch_artist=True,
            showmeans=True,
            manage_ticks=False,
            medianprops={"color": dark, "linewidth": 2.0},
            meanprops={
                "marker": "^",
                "color": dark,
                "markerfacecolor": dark,
                "markeredgecolor": dark,
                "markersize": 5,
            },
            boxprops={"edgecolor": dark},
            whiskerprops={"color": dark},
            capprops={"color": dark},
            flierprops={"color": dark, "markeredgecolor": dark, "markersize": 3},
        )
        for patch in parts["boxes"]:
            patch.set_facecolor(c)
            patch.set_alpha(0.55)
        spread = np.linspace(-0.3, 0.3, b.values.size) * width if b.values.size > 1 else np.zeros(1)
        ax.scatter(x + spread, b.values, s=9, color=c, edgecolors=dark, linewidths=0.4, zorder=3)
    ax.set_xticks(range(len(counts)), [str(c) for c in counts])
    ax.set_xlabel("drones")
    ax.set_ylabel("final effectiveness (%)")
    ax.set_ylim(-5, 105)
    ax.set_title(
        "Effectiveness per drone count (box: quartiles, line: median, triangle: mean, dots: episodes)"
    )
    _legend(
        ax, names, colour, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0
    )  # off the boxes
    return fig


def _legend(ax: Axes, labels: Sequence[str], colour: Mapping[str, str], **where: object) -> None:
    from matplotlib.patches import Patch

    handles = [Patch(facecolor=colour[lab], edgecolor=_darker(colour[lab]), label=lab) for lab in labels]
    ax.legend(handles=handles, fontsize=8, **where)  # type: ignore[arg-type]


# -- Figure 4 --------------------------------------------------------------------------------------------


def plot_timing(
    rows: Sequence[TimingRow], labels: Sequence[Label], focus: int = PAPER_FOCUS_DRONES
) -> Figure:
    """Paper Figure 4: mean time (s) of the first non-zero and of the peak score over the episodes that
    scored; left at ``focus`` drones (the paper's 8), right for every drone count evaluated. A label without
    bars or points is named under the axes with the reason (:func:`herdctl.report.eval_data.timing_gaps`)."""
    colour = colours(labels)
    names = [lab.label for lab in labels]
    fig = new_figure(11, 4.4)
    left, right = fig.subplots(1, 2)
    at = {r.label: r for r in rows if r.drone_count == focus}
    width = 0.8 / max(len(names), 1)
    for k, label in enumerate(names):
        r = at.get(label)
        if r is None or not r.scored:
            continue
        values = [
            np.nan if v is None else v for v in (r.seconds(r.first_nonzero_mean), r.seconds(r.peak_mean))
        ]
        left.bar(
            np.arange(2) + (k - (len(names) - 1) / 2) * width,
            values,
            width * 0.9,
            color=colour[label],
            edgecolor=_darker(colour[label]),
            label=label,
        )
    left.set_xticks([0, 1], ["first non-zero score", "peak score"])
    left.set_xlim(-0.6, 1.6)
    left.set_ylabel("mean time into the episode (s)")
    left.set_title(f"{focus} drones" if at else f"{focus} drones: not evaluated")
    drawn = [lab for lab in names if lab in at and at[lab].scored]
    _legend(left, drawn, colour, loc="upper left")
    counts: set[int] = set()
    for label in names:
        mine = [r for r in rows if r.label == label and r.drone_count is not None]
        counts.update(r.drone_count for r in mine if r.drone_count is not None)
        x = [r.drone_count for r in mine]
        for what, marker, key in (
            ("first non-zero", "o-", "first_nonzero_mean"),
            ("peak", "s--", "peak_mean"),
        ):
            seconds = [r.seconds(getattr(r, key)) for r in mine]
            y = [np.nan if v is None else v for v in seconds]
            if np.isfinite(y).any():
                right.plot(x, y, marker, color=colour[label], label=f"{label}: {what}")
    right.set_xticks(sorted(counts), [str(c) for c in sorted(counts)])
    right.set_xlabel("drones")
    right.set_ylabel("mean time into the episode (s)")
    right.set_title("All drone counts (circles: first non-zero, squares: peak)")
    if right.get_legend_handles_labels()[0]:
        right.legend(fontsize=7)
    for ax in (left, right):
        ax.set_ylim(bottom=0)
    gaps = timing_gaps(rows, names, focus)
    if gaps:
        fig.text(0.01, -0.02, "Not drawn: " + "; ".join(gaps), fontsize=8, color="0.25", va="top", wrap=True)
    fig.tight_layout()
    return fig


# -- Figure 5 --------------------------------------------------------------------------------------------


def draw_segments(axes: Sequence[Axes], segments: TrajectorySegments, drone_colour: str) -> None:
    """Figure 5 (a-d): each segment's paths, with the drones and cows at its end as markers; axes in metres,
    the legend outside the last panel (right of it), so that it covers no cow.

    :param drone_colour: the colour of the controller flying the drones.
    """
    f = segments.frames
    pts = np.concatenate([f.drones.reshape(-1, 2), f.cows.reshape(-1, 2)])
    lo, hi = pts.min(0) - 1.0, pts.max(0) + 1.0
    digits = 0 if f.times[-1] >= 20 else 1
    for k, (ax, (a, b)) in enumerate(zip(axes, segments.bounds, strict=True)):
        d, c = f.drones[a : b + 1], f.cows[a : b + 1]
        for j in range(d.shape[1]):
            ax.plot(d[:, j, 0], d[:, j, 1], color=drone_colour, lw=0.8, alpha=0.6)
        for j in range(c.shape[1]):
            ax.plot(c[:, j, 0], c[:, j, 1], color=COW_COLOUR, lw=0.6, alpha=0.4)
        ax.scatter(d[-1, :, 0], d[-1, :, 1], s=22, marker="s", color=drone_colour, label="drones (end)")
        ax.scatter(c[-1, :, 0], c[-1, :, 1], s=14, color=COW_COLOUR, label="cattle (end)")
        ax.set_xlim(lo[0], hi[0])
        ax.set_ylim(lo[1], hi[1])
        ax.set_aspect("equal")
        ax.set_title(
            f"({'abcd'[k] if k < 4 else k}) {f.times[a]:.{digits}f}-{f.times[b]:.{digits}f} s", fontsize=9
        )
        ax.set_xlabel("x (m)", fontsize=8)
        if k == 0:
            ax.set_ylabel("y (m)", fontsize=8)
        ax.tick_params(labelsize=7)
    axes[-1].legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.03, 1.0), borderaxespad=0.0)


def plot_trajectory(segments: TrajectorySegments, title: str) -> Figure:
    """An episode's trajectory panel alone (a sampled training episode: the learned controller's colour)."""
    fig = new_figure(3.2 * len(segments.bounds), 3.4)
    axes = fig.subplots(1, len(segments.bounds))
    draw_segments(np.atleast_1d(axes), segments, controller_colour(LEARNED))
    fig.suptitle(title, fontsize=10)
    return fig


def _series_axis(
    ax: Axes, p: EpisodeFigure, names: Sequence[tuple[str, str, str]], title: str, ylabel: str
) -> None:
    for name, label, colour in names:
        band = p.bands.get(name)
        if band is not None and band.time.size:
            ax.fill_between(band.time, band.q1, band.q3, color=colour, alpha=0.15, lw=0)
            ax.plot(
                band.time,
                band.median,
                color=colour,
                lw=0.8,
                ls=":",
                label=f"{label}: median of {band.episodes}",
            )
        if p.episode is not None and name in p.episode:
            v = p.episode[name]
            ax.plot(np.arange(v.size) * p.dt, v, color=colour, lw=1.4, label=f"{label}: this episode")
    ax.set_title(title, fontsize=9)
    ax.set_xlabel("time (s)", fontsize=8)
    ax.set_ylabel(ylabel, fontsize=8)
    ax.tick_params(labelsize=7)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=6)
    else:
        ax.text(0.5, 0.5, "no series recorded", transform=ax.transAxes, ha="center", fontsize=8, color="0.4")


def plot_episode(p: EpisodeFigure) -> Figure:
    """Paper Figure 5: (a-d) trajectories over four segments, (e) centroid distance, (f) distribution
    ranges, (g) drone evenness, all over the episode's time in seconds, (h) convergence steps per label; the
    drones and their series in the colour of the episode's controller."""
    top = p.segments is not None
    drone = controller_colour(p.controller or LEARNED)
    fig = new_figure(14, 7.4 if top else 3.8)
    grid = fig.subplots(2 if top else 1, 4, squeeze=False)
    if top:
        draw_segments(grid[0], p.segments, drone)  # type: ignore[arg-type]
    e, f, g, h = grid[-1]
    _series_axis(
        e, p, [("centroid_distance", "centroid distance", drone)], "(e) centroid distance", "distance (m)"
    )
    _series_axis(
        f,
        p,
        [("drone_range", "drones", drone), ("cattle_range", "cattle", COW_COLOUR)],
        "(f) distribution range",
        "range (m)",
    )
    _series_axis(g, p, [("evenness", "evenness", drone)], "(g) drone evenness", "variance (m²)")
    colour = colours(p.labels)
    labels = [lab.label for lab in p.labels if lab.label in p.convergence and p.convergence[lab.label].size]
    if labels:
        parts = h.boxplot(
            [p.convergence[lab] for lab in labels],
            tick_labels=labels,
            showmeans=True,
            patch_artist=True,
            medianprops={"color": INK_COLOUR},
            meanprops={
                "marker": "^",
                "color": INK_COLOUR,
                "markerfacecolor": INK_COLOUR,
                "markeredgecolor": INK_COLOUR,
            },
        )
        for patch, lab in zip(parts["boxes"], labels, strict=True):
            patch.set_facecolor(colour[lab])
            patch.set_alpha(0.55)
        h.tick_params(axis="x", labelrotation=20, labelsize=7)
    h.set_title("(h) centroid convergence (all counts)", fontsize=9)
    h.set_ylabel("control steps", fontsize=8)
    fig.suptitle(p.title, fontsize=10)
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
    colour = colours([Label(name, g.controller, 0) for name, g in zip(names, groups, strict=True)])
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
