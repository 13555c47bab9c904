"""The report's figures read at a glance (issue 19): one colour per controller in every figure and the GIF,
Figure 4 in seconds over integer drone counts with a note for what it leaves out, Figure 5's scene panels in
metres with the legend off the herd, and learning curves of named, smoothed panels with units and level
boundaries. Each test reads the matplotlib objects the plot functions return, not pixels."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest
from matplotlib.colors import to_hex

from herdctl.report import plots, train_plots
from herdctl.report.episode_data import EpisodeFigure, TrajectorySegments, segment_bounds
from herdctl.report.eval_data import BoxGroup, Label, TimingRow, timing_gaps
from herdctl.report.logs import SceneFrames
from herdctl.report.render import _scene
from herdctl.report.stats import box_stats
from herdctl.report.train_data import (
    CURVE_PANELS,
    CurveGroup,
    learning_curve,
    smooth,
    smoothed,
    smoothing_window,
)
from herdctl.tracking.palette import CONTROLLER_COLOURS, COW_COLOUR, controller_colour, rgba

RL, CBF = controller_colour("rl"), controller_colour("cbf")
MPL_ORANGE = (
    "#ff7f0e"  # matplotlib's default median colour, the colour that made a collapsed RL box read as CBF
)


def _hex(colour: object) -> str:
    return to_hex(colour, keep_alpha=False)  # type: ignore[arg-type]


# -- the palette ------------------------------------------------------------------------------------------


def test_every_controller_has_its_own_colour_and_cows_share_none() -> None:
    known = list(CONTROLLER_COLOURS.values())
    assert len(set(known)) == len(known) and COW_COLOUR not in known
    assert controller_colour("someone-new") == controller_colour("someone-new")  # stable for unknown names
    assert controller_colour("someone-new") not in known
    assert rgba("#FF8000", 0.5) == pytest.approx((1.0, 128 / 255, 0.0, 0.5))
    with pytest.raises(ValueError, match="expected '#rrggbb'"):
        rgba("red")


def test_labels_take_their_controllers_colour_and_a_second_folder_a_shade_of_it() -> None:
    labels = [Label("rl [a]", "rl", 0), Label("cbf", "cbf", 1), Label("rl [b]", "rl", 2)]
    colour = plots.colours(labels)
    assert colour["rl [a]"] == RL and colour["cbf"] == CBF
    assert colour["rl [b]"] not in (RL, CBF)
    # the same hue: a blend of the controller's colour with white or black
    import colorsys

    hue = colorsys.rgb_to_hsv(*rgba(RL)[:3])[0]
    assert colorsys.rgb_to_hsv(*rgba(colour["rl [b]"])[:3])[0] == pytest.approx(hue, abs=0.02)


# -- Figure 3 ---------------------------------------------------------------------------------------------


def _box(label: str, count: int, values: list[float]) -> BoxGroup:
    v = np.array(values, dtype=float)
    return BoxGroup(label, count, v, box_stats(v))


def test_figure3_draws_a_collapsed_box_in_its_own_controllers_colour() -> None:
    labels = [Label("rl", "rl", 0), Label("cbf", "cbf", 1)]
    boxes = [_box("rl", 4, [0.0] * 5), _box("cbf", 4, [50.0, 60, 70, 80, 90])]
    ax = plots.plot_effectiveness_boxes(boxes, labels).axes[0]
    line_colours = {_hex(line.get_color()) for line in ax.lines}
    assert MPL_ORANGE not in line_colours
    # every line (medians, whiskers, means) is the dark shade of one controller's colour
    assert line_colours == {plots._darker(RL), plots._darker(CBF)}
    rl_median = [
        ln
        for ln in ax.lines
        if _hex(ln.get_color()) == plots._darker(RL) and list(ln.get_ydata()) == [0.0, 0.0]
    ]
    assert rl_median, "the collapsed RL box draws its median at 0 in the RL colour"
    dots = {_hex(c.get_facecolors()[0]): c.get_offsets()[:, 1].tolist() for c in ax.collections}
    assert dots[RL] == [0.0] * 5 and dots[CBF] == [50.0, 60, 70, 80, 90]  # each episode as a dot
    legend = {
        t.get_text(): _hex(h.get_facecolor())
        for t, h in zip(ax.get_legend().get_texts(), ax.get_legend().legend_handles, strict=True)
    }
    assert legend == {"rl": RL, "cbf": CBF}


# -- Figure 4 ---------------------------------------------------------------------------------------------


def _timing(label: str, count: int, first: float | None, peak: float | None, scored: int) -> TimingRow:
    return TimingRow(label, count, 4, first, peak, scored, 0.1)  # 10 Hz control: 0.1 s per step


def test_figure4_is_in_seconds_over_integer_drone_counts_and_says_what_it_leaves_out() -> None:
    labels = [Label("rl", "rl", 0), Label("cbf", "cbf", 1), Label("strombom", "strombom", 2)]
    rows = [
        _timing("rl", 4, 30.0, 50.0, 2),
        _timing("rl", 8, None, None, 0),  # no episode scored at 8 drones
        _timing("cbf", 4, 20.0, 40.0, 4),
        _timing("cbf", 6, 25.0, 45.0, 4),
        _timing("cbf", 8, 35.0, 60.0, 4),
        _timing("strombom", 4, 10.0, 20.0, 4),  # not evaluated at 8 drones
    ]
    fig = plots.plot_timing(rows, labels)
    left, right = fig.axes
    ticks = [t.get_text() for t in right.get_xticklabels()]
    assert ticks == ["4", "6", "8"] and all(t == str(int(t)) for t in ticks)
    assert "(s)" in left.get_ylabel() and "(s)" in right.get_ylabel()
    # the bars at 8 drones: only the CBF's, in seconds (steps x 0.1 s), in its colour
    bars = [p for p in left.patches if p.get_height() > 0]
    assert sorted(round(p.get_height(), 6) for p in bars) == [3.5, 6.0]
    assert {_hex(p.get_facecolor()) for p in bars} == {CBF}
    cbf_first = next(ln for ln in right.lines if ln.get_label() == "cbf: first non-zero")
    assert cbf_first.get_xdata().tolist() == [4, 6, 8]
    assert np.asarray(cbf_first.get_ydata()) == pytest.approx([2.0, 2.5, 3.5])
    assert _hex(cbf_first.get_color()) == CBF
    note = " ".join(t.get_text() for t in fig.texts)
    assert "rl: no bars, none of its 4 episodes at 8 drones scored above 0" in note
    assert "strombom: no bars, not evaluated at 8 drones" in note


def test_timing_gaps_name_each_missing_label_and_why() -> None:
    rows = [_timing("a", 4, None, None, 0), _timing("a", 8, None, None, 0), _timing("b", 8, 3.0, 4.0, 1)]
    rows.append(_timing("b", 4, None, None, 0))
    assert timing_gaps(rows, ["a", "b", "c"], 8) == [
        "a: no bars, none of its 4 episodes at 8 drones scored above 0",
        "a: no line, no episode scored above 0 at any drone count",
        "b: no point at 4 drones, no episode there scored above 0",
        "c: no bars, not evaluated at 8 drones",
    ]
    assert timing_gaps([_timing("b", 8, 3.0, 4.0, 1)], ["b"], 8) == []


# -- Figure 5 ---------------------------------------------------------------------------------------------


def _frames(steps: int = 9, drones: int = 4, cows: int = 6) -> SceneFrames:
    rng = np.random.default_rng(0)
    return SceneFrames(
        np.arange(steps) * 0.5, rng.normal(size=(steps, drones, 2)) * 3, rng.normal(size=(steps, cows, 2))
    )


def test_figure5_scene_panels_are_in_metres_with_the_legend_outside_them() -> None:
    frames = _frames()
    segments = TrajectorySegments(frames, segment_bounds(len(frames.times)))
    episode = EpisodeFigure(
        title="cbf, 4 drones, episode 0",
        segments=segments,
        episode=None,
        dt=0.5,
        bands={},
        sample_to_step=None,
        convergence={},
        labels=[Label("cbf", "cbf", 0)],
        controller="cbf",
    )
    fig = plots.plot_episode(episode)
    fig.canvas.draw()
    scenes, series = fig.axes[:4], fig.axes[4:]
    assert all(ax.get_xlabel() == "x (m)" for ax in scenes) and scenes[0].get_ylabel() == "y (m)"
    legend = scenes[-1].get_legend()
    assert legend is not None and all(ax.get_legend() is None for ax in scenes[:-1])
    box, panel = legend.get_window_extent(), scenes[-1].get_window_extent()
    assert box.x0 >= panel.x1  # right of the last panel: it covers no cow
    drones, cows = scenes[0].collections
    assert _hex(drones.get_facecolors()[0]) == CBF and _hex(cows.get_facecolors()[0]) == COW_COLOUR
    assert all(ax.get_xlabel() == "time (s)" for ax in series[:3])  # seconds, not control steps
    assert all("(m" in ax.get_ylabel() for ax in series[:3])


def test_the_gif_draws_drones_in_their_controllers_colour() -> None:
    frames = _frames()
    scene = _scene(
        frames,
        np.arange(len(frames.times)),
        "strombom",
        blit=False,
        drone_colour=controller_colour("strombom"),
    )
    scene.update(0)
    ring, drones, cows, _ = scene.dynamic
    assert _hex(drones.get_facecolors()[0]) == controller_colour("strombom")
    assert _hex(ring.get_color()) == controller_colour("strombom")
    assert _hex(cows.get_edgecolors()[0]) == COW_COLOUR
    legend = scene.fig.legends[0]
    assert [t.get_text() for t in legend.get_texts()] == ["drones", "cattle"]
    scene.fig.canvas.draw()
    assert legend.get_window_extent().y1 <= scene.fig.axes[0].get_window_extent().y0  # under the axes


# -- learning curves --------------------------------------------------------------------------------------


def _records(n: int = 40) -> list[dict[str, object]]:
    out = []
    for i in range(n):
        level = 1 + i * 3 // n  # three levels
        out.append(
            {
                "agent_steps": 1000 * (i + 1),
                "level": level,
                "level_name": f"L{level}",
                "episode_return": float(i) if i % 2 else None,
                "episode_seconds": 2.0 + i,
                "success_rate": 0.5,
                "effectiveness": 40.0,
                "episodes": 4,
                "collisions": i % 4,
                "loss/value_loss": 1.0 / (i + 1),
                "loss/entropy_loss": -1.5,
                "loss/approx_kl": 0.01,
                "loss/explained_variance": 0.5,
                "reward/centroid": -0.1,
                "reward/alive": 1.0,
            }
        )
    return out


def test_learning_curves_have_the_named_panels_with_units_smoothing_and_level_lines() -> None:
    curve = learning_curve("run-a", _records())
    window = smoothing_window(curve.steps.size)
    fig = train_plots.plot_learning_curves([CurveGroup("run-a", [curve], {}, window)])
    shown = [ax for ax in fig.axes if ax.get_visible()]
    titles = [ax.get_title() for ax in shown]
    assert titles == [title for title, _ in CURVE_PANELS.values()] + ["reward terms of run-a"]
    assert len(shown) == len(CURVE_PANELS) + 1 == 10  # not one panel per reward term
    for ax, (_, unit) in zip(shown, CURVE_PANELS.values(), strict=False):
        assert ax.get_ylabel() == unit and ax.get_xlabel() == "agent-steps"
    for ax in shown:  # the starts of levels 2 and 3, dashed, marked L2 and L3
        dashed = [ln.get_xdata()[0] for ln in ax.lines if ln.get_linestyle() == "--"]
        assert dashed == [curve.levels[1].start_step, curve.levels[2].start_step]
        assert [t.get_text() for t in ax.texts if t.get_text().startswith("L")] == ["L2", "L3"]
    assert f"trailing mean of {window} logged updates" in fig._suptitle.get_text()  # type: ignore[union-attr]
    terms = shown[-1].get_legend()
    assert [t.get_text() for t in terms.get_texts()] == ["centroid", "alive"]  # the terms logged, not all 14
    collision = shown[3].lines[1]  # smoothed over the raw line
    expected = smooth(100.0 * (np.arange(40) % 4) / 4, window)
    assert np.asarray(collision.get_ydata()) == pytest.approx(expected)
    length = shown[4].lines[1]  # the ended episodes' mean length, s
    assert np.asarray(length.get_ydata()) == pytest.approx(smooth(2.0 + np.arange(40), window))


def test_derived_curves_collision_rate_and_entropy() -> None:
    records = [
        {"agent_steps": 1, "episodes": 4, "collisions": 1, "loss/entropy_loss": -1.25},
        {"agent_steps": 2, "episodes": 0, "collisions": 0},
    ]
    curve = learning_curve("r", records)
    assert curve.values["collision_rate"][0] == 25.0 and np.isnan(curve.values["collision_rate"][1])
    assert curve.values["entropy"][0] == 1.25 and np.isnan(curve.values["entropy"][1])


def test_smoothing_is_a_trailing_mean_that_skips_missing_values() -> None:
    v = np.array([1.0, np.nan, 3.0, 5.0, np.nan, np.nan, np.nan])
    out = smooth(v, 2)
    assert out[:4].tolist() == [1.0, 1.0, 3.0, 4.0] and out[4] == 5.0
    assert np.isnan(out[5]) and np.isnan(out[6])  # the window holds no value
    assert smooth(v, 1)[3] == 5.0
    with pytest.raises(ValueError, match="allowed >= 1"):
        smooth(v, 0)
    assert smoothing_window(10) == 1 and smoothing_window(400) == 20 and smoothing_window(10_000) == 50
    curve = smoothed(learning_curve("r", _records(4)), 2)
    assert curve.values["loss/value_loss"].tolist() == pytest.approx([1.0, 0.75, 5 / 12, 7 / 24])


# -- episode return (training's /train/metrics) -----------------------------------------------------------


def test_episode_return_is_each_drones_reward_summed_over_its_episode() -> None:
    from herdctl.train.callback import CurriculumCallback

    herding = SimpleNamespace(n_worlds=2, last_reward=None, last_terminal=None)
    callback = CurriculumCallback(SimpleNamespace(herding=herding), mcap=None, ui=None)  # type: ignore[arg-type]
    mask = np.array([True, True, False, True, False, False])  # 2 worlds x 3 slots: 2 and 1 drones flying
    steps = [np.array([1.0, 3.0, 9.0, 10.0, 9.0, 9.0]), np.array([2.0, 2.0, 9.0, 20.0, 9.0, 9.0])]
    herding.last_reward = steps[0]
    callback._add_returns(mask)
    assert callback.episode_returns == []
    herding.last_reward = steps[1]
    herding.last_terminal = SimpleNamespace(worlds=np.array([0]))  # world 0's episode ends
    callback._add_returns(mask)
    assert callback.episode_returns == [4.0]  # drones (1 + 2) and (3 + 2): mean 4; padded slots left out
    herding.last_terminal = SimpleNamespace(worlds=np.array([0, 1]))
    herding.last_reward = np.ones(6)
    callback._add_returns(mask)
    assert callback.episode_returns == [4.0, 1.0, 31.0]  # world 0 started again; world 1: 10 + 20 + 1
