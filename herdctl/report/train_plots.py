"""Drawing the report's training figures with matplotlib (as :mod:`herdctl.report.plots`, on Agg canvases):
learning curves over agent-steps with their reward terms, and periodic evaluations' time to quality, from
the data :mod:`herdctl.report.train_data` computes."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from herdctl.report.plots import new_figure, run_colours
from herdctl.report.train_data import (
    CURVE_PANELS,
    REWARD_TERMS,
    CurveGroup,
    LearningCurve,
    TimeToQuality,
    mean_level_starts,
    smoothed,
)
from herdctl.tracking.formats import EVAL_SCORES


def plot_learning_curves(groups: Sequence[CurveGroup]) -> Figure:
    """The learning curves over agent-steps: a panel per :data:`~herdctl.report.train_data.CURVE_PANELS`
    entry (episode return, success rate, effectiveness, collision rate, the PPO diagnostics), then the reward
    terms together in one panel. Each run's curves are smoothed over its group's window (the trailing mean
    of that many logged updates, raw values faint behind them); several seeds of one config as the mean of
    their smoothed curves +- one standard deviation; dashed lines where the (first) group entered each
    curriculum level (mean over its runs), marked with the level's number."""
    panels = list(CURVE_PANELS)
    cols = 3
    rows = -(-(len(panels) + 1) // cols)
    fig = new_figure(5.2 * cols, 3.0 * rows + 0.6)
    axes = np.atleast_1d(fig.subplots(rows, cols)).ravel()
    style = run_colours([g.name for g in groups])
    starts = mean_level_starts(groups[0].curves) if groups else []
    window = max((g.window for g in groups), default=1)
    for ax, metric in zip(axes, panels, strict=False):
        drawn = False
        for g in groups:
            c, ls = style[g.name]
            if len(g.curves) == 1:
                raw = g.curves[0]
                ok = np.isfinite(raw.values[metric])
                if not ok.any():
                    continue
                ax.plot(raw.steps[ok], raw.values[metric][ok], color=c, lw=0.6, alpha=0.25)
                smooth = smoothed(raw, g.window).values[metric]
                ok = np.isfinite(smooth)
                ax.plot(raw.steps[ok], smooth[ok], color=c, lw=1.4, ls=ls, label=g.name)
            else:
                band = g.bands[metric]
                ok = np.isfinite(band.mean)
                if not ok.any():
                    continue
                lo, hi = band.mean - band.std, band.mean + band.std
                ax.fill_between(band.steps[ok], lo[ok], hi[ok], color=c, alpha=0.2, lw=0)
                ax.plot(band.steps[ok], band.mean[ok], color=c, lw=1.4, ls=ls, label=f"{g.name}: mean ± sd")
            drawn = True
        title, unit = CURVE_PANELS[metric]
        _curve_axis(ax, title, unit, starts)
        if unit.endswith("(%)"):
            ax.set_ylim(-3, 103)
        if not drawn:
            ax.text(
                0.5,
                0.5,
                "not logged by these runs",
                transform=ax.transAxes,
                ha="center",
                fontsize=8,
                color="0.4",
            )
    terms = axes[len(panels)]
    if groups:
        _reward_terms(terms, groups[0].curves[0], groups[0].window)
    _curve_axis(
        terms, f"reward terms of {groups[0].name if groups else '-'}", "unweighted, per agent-step", starts
    )
    for ax in axes[len(panels) + 1 :]:
        ax.set_visible(False)
    handles, names = axes[0].get_legend_handles_labels()
    if not handles:
        handles, names = next(
            (a.get_legend_handles_labels() for a in axes if a.get_legend_handles_labels()[0]), ([], [])
        )
    if handles:
        fig.legend(
            handles,
            names,
            loc="upper left",
            ncols=min(3, len(names)),
            fontsize=9,
            bbox_to_anchor=(0.0, 0.975),
        )
    levels = ", ".join(f"L{level} {name}" for level, name, _ in starts)
    fig.suptitle(
        f"smoothed: trailing mean of {window} logged update{'s' if window > 1 else ''} (faint: every update);"
        f" dashed: curriculum level starts ({levels or 'no levels logged'})",
        fontsize=10,
        x=0.005,
        y=0.995,
        ha="left",
    )
    fig.tight_layout(rect=(0.0, 0.0, 1.0, 0.93))
    return fig


def _curve_axis(ax: Axes, title: str, unit: str, starts: Sequence[tuple[int, str, float]]) -> None:
    """Title, units, agent-steps ticks and the level boundaries of one learning-curve panel."""
    from matplotlib.ticker import EngFormatter

    for level, _, step in starts[1:]:
        ax.axvline(step, color="0.55", ls="--", lw=0.7)
        ax.annotate(
            f"L{level}",
            (step, 1.0),
            xycoords=("data", "axes fraction"),
            fontsize=7,
            rotation=90,
            va="top",
            ha="right",
            color="0.3",
        )
    ax.set_title(title, fontsize=10)
    ax.set_ylabel(unit, fontsize=9)
    ax.set_xlabel("agent-steps", fontsize=9)
    ax.xaxis.set_major_formatter(EngFormatter(sep=""))
    ax.tick_params(labelsize=8)


def _reward_terms(ax: Axes, curve: LearningCurve, window: int) -> None:
    """The reward terms a run logged (those not zero throughout), each smoothed, in one panel."""
    from matplotlib import colormaps

    smooth = smoothed(curve, window)
    terms = [
        t
        for t in REWARD_TERMS
        if np.isfinite(curve.values[f"reward/{t}"]).any()
        and np.nanmax(np.abs(curve.values[f"reward/{t}"])) > 0
    ]
    cmap = colormaps["tab20"]
    for i, term in enumerate(terms):
        v = smooth.values[f"reward/{term}"]
        ok = np.isfinite(v)
        ax.plot(curve.steps[ok], v[ok], color=cmap(i % 20), lw=1.0, label=term)
    if terms:
        ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.02, 1.0), borderaxespad=0.0)
    else:
        ax.text(
            0.5, 0.5, "no reward terms logged", transform=ax.transAxes, ha="center", fontsize=8, color="0.4"
        )


def _score_axis(curves: Sequence[TimeToQuality]) -> str:
    """The y axis' label: the runs' score, or ``score`` where runs of different tasks share the plot."""
    names = {q.score_name for q in curves}
    return EVAL_SCORES.get(names.pop(), "score") if len(names) == 1 else "score (see legend)"


def plot_time_to_quality(curves: Sequence[TimeToQuality]) -> Figure:
    """Each run's periodic evaluations: its score (effectiveness, or with ``task=drive`` the share of the
    herd in the paddock) at its drone count against agent-steps (left) and training wall time (right); a
    marker at the best point."""
    fig = new_figure(10, 3.4)
    left, right = fig.subplots(1, 2)
    style = run_colours([q.run for q in curves])
    for q in curves:
        c, ls = style[q.run]
        for ax, x in ((left, q.steps), (right, q.wall_s / 60.0)):
            ax.plot(
                x,
                q.score,
                color=c,
                lw=1.0,
                ls=ls,
                marker=".",
                ms=3,
                label=f"{q.run} ({q.drone_count} drones, {q.score_name.replace('_', ' ')})",
            )
            if q.best is not None:
                ax.plot(x[q.best], q.score[q.best], color=c, marker="*", ms=9, ls="none")
    for ax, label in ((left, "agent-steps"), (right, "training wall time, min")):
        ax.set_xlabel(label, fontsize=8)
        ax.set_ylabel(f"{_score_axis(curves)}, %", fontsize=8)
        ax.set_ylim(-2, 102)
        ax.tick_params(labelsize=7)
    left.set_title("score against agent-steps (dev split)", fontsize=9)
    right.set_title("score against wall time", fontsize=9)
    left.legend(fontsize=7, loc="lower right")
    fig.tight_layout()
    return fig
