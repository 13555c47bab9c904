"""What a person sees while training runs: the ETA's arithmetic, the compact plain line every few seconds, the
live panel, and the line at a level's end."""

from __future__ import annotations

import io
import logging

import pytest
from conftest import TINY_TRAIN
from rich.console import Console

from herdctl.config.hydra import compose
from herdctl.progress import Ticker, format_count, format_duration, format_percent, live_display
from herdctl.train.display import CurriculumClock, Snapshot, TrainingDisplay
from herdctl.train.plan import plan_training


def test_durations_counts_and_percentages_read_at_a_glance() -> None:
    assert [format_duration(s) for s in (7.4, 723, 3723, 100_000)] == ["0:07", "12:03", "1:02:03", "27:46:40"]
    assert format_duration(None) == "-" and format_duration(float("inf")) == "-"
    counts = [format_count(n) for n in (950, 12_340, 1_234_567, 110_000_000)]
    assert counts == ["950", "12.3 k", "1.23 M", "110 M"]
    assert format_percent(0.125) == "12.5 %" and format_percent(None) == "-"


def test_a_ticker_is_due_first_and_then_once_per_interval() -> None:
    now = [0.0]
    ticker = Ticker(5.0, clock=lambda: now[0])
    due = []
    for t in (0.0, 1.0, 4.9, 5.0, 6.0, 10.1, 10.2):
        now[0] = t
        due.append(ticker.due())
    assert due == [True, False, False, True, False, True, False]
    with pytest.raises(ValueError, match="interval_s"):
        Ticker(0.0)


def test_live_only_on_a_terminal_unless_asked() -> None:
    class Tty(io.StringIO):
        def isatty(self) -> bool:
            return True

    assert live_display("auto", Tty()) and not live_display("auto", io.StringIO())
    assert live_display("live", io.StringIO()) and not live_display("plain", Tty())


def test_the_eta_runs_every_level_left_to_its_budget_at_this_attempts_rate() -> None:
    start = Snapshot(level=0, level_steps=0, agent_steps=0, wall_s=0.0)
    clock = CurriculumClock([100, 200, 300], end=3, eval_every=0, start=start)
    assert clock.remaining_steps(0, 40) == 60 + 200 + 300
    assert clock.remaining_steps(1, 250) == 300  # a level past its budget (the last rollout overshoots)
    assert clock.estimate(start).seconds is None  # no rate before the first update
    clock.at_rollout_boundary(start)
    # The first rollout's end, 40 agent-steps in 1 s, before its update: no whole PPO cycle yet, no rate
    # (40/s would count the rollout without the update that trains on it).
    assert clock.estimate(Snapshot(level=0, level_steps=40, agent_steps=40, wall_s=1.0)).rate is None
    clock.at_rollout_boundary(Snapshot(level=0, level_steps=40, agent_steps=40, wall_s=4.0))  # update done
    eta = clock.estimate(
        Snapshot(level=0, level_steps=80, agent_steps=80, wall_s=5.0)
    )  # the next rollout's end
    assert eta.rate == pytest.approx(10.0) and eta.seconds == pytest.approx((20 + 200 + 300) / 10.0)
    assert "every level left runs to its budget" in eta.assumes()
    # stop_level: levels past the end do not count.
    assert CurriculumClock([100, 200, 300], end=2, eval_every=0, start=start).remaining_steps(0, 0) == 300


def test_the_eta_excludes_evaluations_from_the_rate_and_adds_those_left() -> None:
    # A resumed attempt: the rate is its own (steps and seconds since it started), evaluations excluded.
    start = Snapshot(level=1, level_steps=0, agent_steps=1000, wall_s=500.0, evals_wall_s=100.0, evals=1)
    clock = CurriculumClock([1000, 2000, 3000], end=3, eval_every=1500, start=start)
    clock.at_rollout_boundary(start)
    clock.at_rollout_boundary(
        Snapshot(level=1, level_steps=500, agent_steps=1500, wall_s=600.0, evals_wall_s=150.0, evals=2)
    )
    now = Snapshot(level=1, level_steps=500, agent_steps=1500, wall_s=600.0, evals_wall_s=150.0, evals=2)
    eta = clock.estimate(now)
    assert eta.rate == pytest.approx(500 / 50.0)  # 100 s, of which 50 evaluating
    assert eta.remaining_steps == 1500 + 3000
    # Multiples of 1500 in (1500, 6000]: 3000, 4500, 6000; plus the run's final evaluation.
    assert eta.evaluations == 4 and eta.eval_s == pytest.approx(50.0)
    assert eta.seconds == pytest.approx(4500 / 10.0 + 4 * 50.0)
    assert "+ 4 evaluations (50 s each)" in eta.assumes()


def test_before_its_first_whole_cycle_a_resumed_attempt_goes_at_the_runs_last_rate() -> None:
    start = Snapshot(level=1, level_steps=0, agent_steps=1000, wall_s=500.0, evals_wall_s=100.0, evals=1)
    rollout_end = Snapshot(level=1, level_steps=400, agent_steps=1400, wall_s=501.0, evals_wall_s=100.0)
    resumed = CurriculumClock([1000, 2000], end=2, eval_every=0, start=start, prior_rate=7.0)
    resumed.at_rollout_boundary(start)
    assert resumed.estimate(rollout_end).rate == pytest.approx(7.0)  # the checkpoint's, not 400/s
    # A checkpoint without one: the earlier attempts' average, 1000 agent-steps in 400 s of training.
    older = CurriculumClock([1000, 2000], end=2, eval_every=0, start=start)
    older.at_rollout_boundary(start)
    assert older.estimate(rollout_end).rate == pytest.approx(2.5)
    # Its own once it has one: 800 agent-steps over a 100 s cycle.
    after = Snapshot(level=1, level_steps=800, agent_steps=1800, wall_s=600.0, evals_wall_s=100.0)
    resumed.at_rollout_boundary(after)
    assert resumed.estimate(rollout_end).rate == pytest.approx(8.0)


@pytest.fixture(scope="module")
def plan():
    return plan_training(compose(list(TINY_TRAIN)))


def test_plain_mode_logs_one_compact_line_every_few_seconds(plan, caplog) -> None:
    now = [0.0]
    start = Snapshot(0, 0, 0, 0.0)
    ui = TrainingDisplay(plan, "runs/x", start, mode="plain", interval_s=5.0, clock=lambda: now[0])
    budget = plan.curriculum.levels[0].promotion.max_timesteps
    metrics = {"success_rate": 0.25, "effectiveness": 12.5, "collisions": 3, "reward/centroid": 0.1}
    caplog.set_level(logging.INFO, logger="herdctl.train")
    with ui:
        for t in range(12):  # a PPO cycle every second: a rollout of 0.1 s, then its update
            now[0] = float(t)
            ui.at_rollout_boundary(Snapshot(0, 100 * t, 100 * t, float(t)))
            steps = 100 * (t + 1)
            ui.update(Snapshot(0, steps, steps, t + 0.1), metrics)
    lines = [r.getMessage() for r in caplog.records]
    assert len(lines) == 4  # at 0 s, at 1 s (the first ETA, not held back to 5 s), at 5 and 10 s
    assert "| -/s |" in lines[0] and "ETA <= -" in lines[0]  # a new run's first rollout: no rate yet
    assert "| 100/s |" in lines[1] and "0:01 elapsed" in lines[1] and "ETA <= -" not in lines[1]
    assert "0:05 elapsed" in lines[2]
    line = lines[-1]
    assert len(line) < 160 and "reward" not in line  # not every reward term
    assert line.startswith(f"level 1/7 formation-1 1.1 k/{format_count(budget)}")
    assert "success 25.0 %" in line and "eff 12.5 %" in line and "3 coll" in line
    assert "| 100/s |" in line and "0:10 elapsed" in line and "ETA <= " in line


def test_the_live_panel_shows_the_run_folder_bars_rate_and_eta(plan) -> None:
    out = io.StringIO()
    console = Console(file=out, width=150, force_terminal=True, color_system=None)
    start = Snapshot(0, 0, 0, 0.0)
    ui = TrainingDisplay(plan, "runs/2026-12-15/14-00-00-smoke", start, mode="live", console=console)
    metrics = {"success_rate": 0.5, "effectiveness": 40.0, "episodes": 7, "reward/centroid": 0.25}
    ui.at_rollout_boundary(start)
    ui.at_rollout_boundary(Snapshot(1, 300, 1300, 10.0))
    ui.update(Snapshot(1, 350, 1350, 10.5), metrics)
    console.print(ui)
    text = out.getvalue()
    for expected in (
        "runs/2026-12-15/14-00-00-smoke",
        "level 2/7 formation-2",
        "curriculum",
        "success 50.0 % (promotes at",
        "130 agent-steps/s",
        "ETA <= ",
        "every level left runs to its budget",
        "final effectiveness 40.0 %",
        "centroid",
    ):
        assert expected in text, expected


def test_a_level_end_is_one_line_with_how_it_ended_and_the_eta(plan, caplog) -> None:
    ui = TrainingDisplay(plan, "runs/x", Snapshot(0, 0, 0, 0.0), mode="plain")
    ui.at_rollout_boundary(Snapshot(0, 0, 0, 0.0))
    ui.at_rollout_boundary(Snapshot(1, 800, 1900, 19.0))  # 100 agent-steps/s
    caplog.set_level(logging.INFO, logger="herdctl.train")
    eta = ui.level_ended(Snapshot(1, 900, 2000, 20.0), mastered=False, success_rate=0.125, episodes=40)
    (line,) = [r.getMessage() for r in caplog.records]
    assert line.startswith("level 2/7 formation-2 done (budget spent): success 12.5 %")
    assert "2,000 agent-steps" in line and "0:20 elapsed" in line
    budgets = [lv.promotion.max_timesteps for lv in plan.curriculum.levels]
    assert eta.remaining_steps == sum(budgets[2:])  # level 3 on, from its start
    assert eta.seconds == pytest.approx(sum(budgets[2:]) / 100.0)


def test_eval_progress_counts_episodes_per_drone_count_and_prints_lines_when_piped() -> None:
    from herdctl.evaluate.display import EvalProgress
    from herdctl.protocol.play import BatchProgress

    now = [0.0]
    out = io.StringIO()
    clock = lambda: now[0]  # noqa: E731
    ui = EvalProgress("cbf", [4, 8], 3, horizon=10, mode="plain", interval_s=5.0, stream=out, clock=clock)
    with ui:
        for count in (4, 8):
            for first, size in ((0, 2), (2, 1)):  # batches of 2 and 1 episodes
                for t in range(1, 11):
                    now[0] += 1.0
                    ended = size if t == 10 else (1 if count == 8 and first == 0 and t >= 5 else 0)
                    ui.step(BatchProgress(count, first, size, t, 10, ended))
                    if count == 4 and first == 0 and t == 5:
                        assert ui.fraction() == pytest.approx(10 / 60)  # 2 episodes x 5 of 6 x 10 steps
                        assert ui.eta_s() == pytest.approx(now[0] * 5)
    lines = out.getvalue().splitlines()
    assert lines[-1].startswith("eval cbf: 8 drones 3/3 episodes | all 6/6 episodes (100 %)")
    assert "ETA 0:00" in lines[-1]
    assert any("4 drones 2/3 episodes" in line for line in lines)  # a line at every batch's end
    assert any("(batch of 2 at step" in line and "8 drones 1/3" in line for line in lines)  # one ended early
    assert 6 <= len(lines) < 60 / 5 + 4 + 1  # every 5 s and at each batch's end, not every step


def test_tables_printed_to_a_pipe_keep_every_heading_whole(tiny_evals, capsys) -> None:
    import json

    from herdctl.evaluate.display import print_summary
    from herdctl.progress import TABLE_WIDTH, table_console

    console = table_console()  # pytest captures stdout: not a terminal
    assert not console.is_terminal and console.width == TABLE_WIDTH
    summary = json.loads((tiny_evals["cbf"] / "summary.json").read_text())["rows"]
    print_summary(summary, console)
    out = capsys.readouterr().out
    header = next(line for line in out.splitlines() if "controller" in line)
    for heading in ("controller", "episodes", "collisions", "unsafe", "closest m", "shielded", "infeasible"):
        assert heading in header, (heading, header)
    assert "…" not in out
    squeezed = Console(file=io.StringIO(), width=80)  # what rich does without the width: headings cut
    print_summary(summary, squeezed)
    assert "…" in squeezed.file.getvalue()


def test_a_resumed_runs_first_progress_counts_its_updates_time_too(tmp_path, monkeypatch) -> None:
    """A resumed run's first progress line and /train/metrics record come at its first rollout's end,
    before that rollout's update: their rate must not be the rollout's alone. Here every PPO update takes
    60 s more on the trainer's clock (a clock of the test's, so that the machine's load does not matter), so
    that it outlasts its rollout many times, as the paper preset's update does (the first rollout after the
    resume took 5 s under load 8, start-up included). The resumed attempt's true
    rate: its agent-steps since the resume over its seconds since the resume, at its end."""
    import re
    import types
    from pathlib import Path

    from conftest import SHORT_TRAIN, interrupt_and_resume

    import herdctl.train.trainer as trainer_module
    from herdctl.tracking import McapLogReader, flatten_metrics
    from herdctl.tracking.checkpoint import read_state
    from herdctl.train.ppo import HerdingPPO

    real = trainer_module.time.perf_counter
    extra = [0.0]  # seconds the updates have added to the trainer's clock
    monkeypatch.setattr(trainer_module, "time", types.SimpleNamespace(perf_counter=lambda: real() + extra[0]))
    update = HerdingPPO.train

    def long_update(self: HerdingPPO) -> None:
        update(self)
        extra[0] += 60.0

    monkeypatch.setattr(HerdingPPO, "train", long_update)
    run_dir = Path(interrupt_and_resume(list(SHORT_TRAIN), tmp_path, at_step=200))
    reader = McapLogReader(run_dir / "logs" / "train-2.mcap")
    (start,) = [m.data for m in reader.iter_messages("/train/run")]
    saved = read_state(run_dir / "checkpoints" / start["resumed_from"])
    metrics = [flatten_metrics(m.data) for m in reader.iter_messages("/train/metrics")]
    assert len(metrics) >= 4  # the true rate spans several updates
    first, last = metrics[0], metrics[-1]
    steps, seconds = saved["agent_steps"], saved["counters"]["wall_s"]
    true_rate = (last["agent_steps"] - steps) / (last["wall_s"] - seconds)
    # The rollout's alone, what the first record's figures gave before: several times the true rate.
    assert (first["agent_steps"] - steps) / (first["wall_s"] - seconds) > 3 * true_rate
    # The first plain line after the resume, as the console and herdctl.log show it.
    log = (run_dir / "herdctl.log").read_text().splitlines()
    resumed = next(i for i, line in enumerate(log) if "resuming " in line)
    line = next(line for line in log[resumed:] if " | run " in line)
    found = re.search(r"\| ([\d.,]+)( k| M)?/s \|", line)
    assert found is not None, line
    value, unit = found.groups()
    shown = float(value.replace(",", "")) * {None: 1.0, " k": 1e3, " M": 1e6}[unit]
    assert 0.5 < shown / true_rate < 2.0, line
    # The record's rate of the ETA, and the per-window rate (over whole PPO cycles).
    assert 0.5 < first["eta_agent_steps_per_s"] / true_rate < 2.0
    assert first["agent_steps_per_s"] is None  # its window holds a rollout but no update yet
    later = [m["agent_steps_per_s"] for m in metrics[1:]]
    assert all(0.5 < rate / true_rate < 2.0 for rate in later)
