"""What a person sees while training runs: the run folder first, then progress per level and for the whole
curriculum (agent-steps against the budget, rate, elapsed time, ETA, the level's success rate), drawn live
on a terminal (``train.display=live``, or ``auto`` on a terminal) and as one compact log line every
``train.display_every`` seconds elsewhere (``plain``). Every level's end is one line in either mode.

The ETA is an upper bound: a level ends when its promotion rule is met or its budget
(``promotion.max_timesteps``) is spent, and only the budget is known in advance. It assumes every level left
runs to its budget at the agent-steps per second this attempt has trained at (evaluations excluded), plus
the periodic evaluations (``train.eval``) that budget would reach, at the seconds this run's took.

The rate is measured over whole PPO cycles, from one rollout boundary to another (:meth:`CurriculumClock.
at_rollout_boundary`), so every rollout's agent-steps come with the update that trains on them. A progress
line is drawn at a rollout's end, before its update: a rate taken from the attempt's start to there would
count every rollout but one update fewer, and the first line of an attempt none at all (the paper preset's
update takes several times its rollout, so a resumed run's first line read 40 k/s for 7 k/s). Until an
attempt has run one whole cycle, the rate is the one the run last trained at (a resumed run's checkpoint
holds its last logged cycles' rate); a new run has none, and its first line shows no rate or ETA.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import Any

from rich.console import Console, Group
from rich.live import Live
from rich.progress_bar import ProgressBar
from rich.table import Table
from rich.text import Text

from herdctl.progress import Ticker, format_count, format_duration, format_percent, live_display

log = logging.getLogger("herdctl.train")

ETA_ASSUMES = "every level left runs to its budget; promotion ends levels sooner"


@dataclass(frozen=True)
class Snapshot:
    """Where a run stands, at a PPO update or a level's end.

    :param level: the level being trained (0-based index; shown 1-based).
    :param level_steps: agent-steps trained in that level so far.
    :param agent_steps: agent-steps trained in the run so far (all attempts).
    :param wall_s: training wall seconds so far, all attempts (evaluations included).
    :param evals_wall_s: of which spent in periodic evaluations.
    :param evals: periodic evaluations so far.
    """

    level: int
    level_steps: int
    agent_steps: int
    wall_s: float
    evals_wall_s: float = 0.0
    evals: int = 0


@dataclass(frozen=True)
class Eta:
    """The time left if every level runs to its budget (an upper bound; see the module's card).

    :param seconds: the estimate, s; None while there is no rate.
    :param remaining_steps: agent-steps left on the budgets.
    :param rate: agent-steps per training second (:meth:`CurriculumClock.rate`), or None.
    :param evaluations: periodic evaluations those agent-steps reach (the run's final one included).
    :param eval_s: mean seconds of one evaluation in this run, or None before the first.
    """

    seconds: float | None
    remaining_steps: int
    rate: float | None
    evaluations: int = 0
    eval_s: float | None = None

    def assumes(self) -> str:
        """What the estimate assumes, in words."""
        rate = "-" if self.rate is None else format_count(self.rate)
        text = f"{ETA_ASSUMES}; at {rate} agent-steps/s"
        if self.evaluations:
            each = "not yet timed" if self.eval_s is None else f"{self.eval_s:.0f} s each"
            text += f", + {self.evaluations} evaluation{'s' * (self.evaluations > 1)} ({each})"
        return text


class CurriculumClock:
    """Counts a run's way through its levels' budgets and estimates the time left (:class:`Eta`).

    :param budgets: every level's agent-step budget (``promotion.max_timesteps``), in curriculum order.
    :param end: one past the last level trained (``curriculum.end``).
    :param eval_every: agent-steps between periodic evaluations (0: none).
    :param start: where this attempt started (the rate is this attempt's own, see :meth:`rate`).
    :param prior_rate: agent-steps/s the run trained at last, before this attempt (a resumed run's checkpoint
        holds it), or None.
    """

    def __init__(
        self,
        budgets: Sequence[int],
        end: int,
        eval_every: int,
        start: Snapshot,
        prior_rate: float | None = None,
    ) -> None:
        self.budgets = [int(b) for b in budgets]
        self.end = int(end)
        self.eval_every = int(eval_every)
        self.start = start
        self.prior_rate = prior_rate
        self.first: Snapshot | None = None  # this attempt's first rollout boundary
        self.last: Snapshot | None = None  # its latest

    def at_rollout_boundary(self, now: Snapshot) -> None:
        """Note a rollout boundary: the previous PPO update done, the next rollout not begun.

        :param now: where the run stands there.
        """
        if self.first is None:
            self.first = now
        self.last = now

    def remaining_steps(self, level: int, level_steps: int) -> int:
        """Agent-steps left if ``level`` and every later level trained run to their budgets."""
        if level >= self.end:
            return 0
        left = max(0, self.budgets[level] - int(level_steps))
        return left + sum(self.budgets[level + 1 : self.end])

    def rate(self) -> float | None:
        """Agent-steps per training second, evaluations excluded: over this attempt's whole PPO cycles (its
        first rollout boundary to its latest). Before it has run one: ``prior_rate``, else the attempts
        before it on average (the ``start`` snapshot's agent-steps over its training seconds, start-up
        included); None in a new run's first cycle.

        :return: the rate in agent-steps/s, or None.
        """
        if self.first is not None and self.last is not None:
            rate = cycle_rate(self.first, self.last)
            if rate is not None:
                return rate
        if self.prior_rate is not None and self.prior_rate > 0:
            return float(self.prior_rate)
        return cycle_rate(Snapshot(level=0, level_steps=0, agent_steps=0, wall_s=0.0), self.start)

    def estimate(self, now: Snapshot) -> Eta:
        """The ETA from ``now`` (a rollout's end, or a level's) at :meth:`rate`.

        :param now: where the run stands.
        :return: the estimate and what it assumes.
        """
        remaining = self.remaining_steps(now.level, now.level_steps)
        rate = self.rate()
        evaluations, eval_s = 0, None
        if self.eval_every > 0:
            a = now.agent_steps
            evaluations = (a + remaining) // self.eval_every - a // self.eval_every
            if evaluations or now.evals:
                evaluations += 1  # the run's end is evaluated once more (train.eval)
            done = now.evals - self.start.evals
            if done > 0:
                eval_s = (now.evals_wall_s - self.start.evals_wall_s) / done
            elif now.evals > 0:
                eval_s = now.evals_wall_s / now.evals
        if rate is None:
            return Eta(None, remaining, None, evaluations, eval_s)
        seconds = remaining / rate + evaluations * (eval_s or 0.0)
        return Eta(seconds, remaining, rate, evaluations, eval_s)


class TrainingDisplay:
    """The run's progress, live or as log lines (see the module's card).

    :param plan: the training plan (levels, budgets, the evaluation's period).
    :param run_path: the run folder, shown first.
    :param start: where this attempt starts.
    :param mode: ``auto`` (live on a terminal, else plain), ``live`` or ``plain``.
    :param interval_s: seconds between plain lines.
    :param console: where the live display draws (default: stdout).
    :param clock: seconds, monotonic (tests pass their own).
    :param prior_rate: agent-steps/s the run trained at before this attempt (:class:`CurriculumClock`).
    """

    def __init__(
        self,
        plan: Any,
        run_path: str | Path,
        start: Snapshot,
        mode: str = "auto",
        interval_s: float = 5.0,
        console: Console | None = None,
        clock: Any = time.monotonic,
        prior_rate: float | None = None,
    ) -> None:
        self.levels = plan.curriculum.levels
        self.run_path = str(run_path)
        every = plan.train.eval.every if plan.train.eval.enabled else 0
        budgets = [level.promotion.max_timesteps for level in self.levels]
        self.eta_clock = CurriculumClock(budgets, plan.curriculum.end, every, start, prior_rate)
        self.console = console
        self.live_mode = live_display(mode, console.file if console is not None else None)
        self.ticker = Ticker(interval_s, clock)
        self._line_lacked_eta = False  # the last plain line printed showed no ETA
        self.clock = clock
        self.now = start
        self.seen_at = clock()
        self.metrics: dict[str, Any] = {}
        self.eta: Eta | None = None
        self.status = ""
        self._live: Live | None = None

    def __enter__(self) -> TrainingDisplay:
        if self.live_mode:
            self._live = Live(self, console=self.console or Console(), refresh_per_second=2, transient=False)
            self._live.__enter__()
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        if self._live is not None:
            self._live.__exit__(exc_type, exc, tb)
            self._live = None

    # -- what the trainer tells it --------------------------------------------------------------------------
    def update(self, now: Snapshot, metrics: dict[str, Any]) -> Eta:
        """A PPO update's metrics (:class:`herdctl.train.callback.CurriculumCallback`); returns the ETA."""
        self.now, self.seen_at, self.metrics = now, self.clock(), metrics
        eta = self.eta_clock.estimate(now)
        self.eta = eta
        # A new run's first line has no ETA (no whole cycle yet): the first line that can give one is
        # printed at once rather than a plain interval later, so an ETA shows within seconds of the start.
        first_eta = self._line_lacked_eta and eta.seconds is not None
        if self._live is None and (self.ticker.due() or first_eta):
            log.info(self.line(now, metrics, eta))
            self._line_lacked_eta = eta.seconds is None
        return eta

    def at_rollout_boundary(self, now: Snapshot) -> None:
        """A rollout is about to start (the previous update is done): a point the rate is measured from
        and to (:meth:`CurriculumClock.at_rollout_boundary`).

        :param now: where the run stands there.
        """
        self.eta_clock.at_rollout_boundary(now)

    def set_status(self, text: str) -> None:
        """A note under the live bars (e.g. an evaluation in progress); empty to clear it."""
        self.status = text

    def level_ended(self, now: Snapshot, mastered: bool, success_rate: float, episodes: int) -> Eta:
        """One line at a level's end, in either mode: how it ended, and the ETA of the rest."""
        self.now, self.seen_at = now, self.clock()
        level = self.levels[now.level]
        rule = level.promotion
        how = "promoted" if mastered else "budget spent"
        eta = self.eta_clock.estimate(Snapshot(now.level + 1, 0, *_after_level(now)))
        self.eta = eta
        log.info(
            "level %d/%d %s done (%s): success %s over the last %d of %d episodes (promotes at %s), "
            "%s agent-steps; run %s agent-steps, %s elapsed, ETA <= %s (%s)",
            now.level + 1,
            len(self.levels),
            level.name,
            how,
            format_percent(success_rate),
            min(episodes, rule.window),
            episodes,
            format_percent(rule.success_rate),
            f"{now.level_steps:,}",
            f"{now.agent_steps:,}",
            format_duration(now.wall_s),
            format_duration(eta.seconds),
            eta.assumes(),
        )
        return eta

    # -- how it looks -----------------------------------------------------------------------------------
    def line(self, now: Snapshot, metrics: dict[str, Any], eta: Eta) -> str:
        """The compact plain line, e.g. ``level 2/7 formation-2 1.23 M/4 M (31 %) | run 2.35 M/110 M (2 %) |
        18.2 k/s | success 12.0 % | eff 34.5 % | 3 coll | 5:12 elapsed | ETA <= 1:40:00``."""
        level = self.levels[now.level]
        budget = level.promotion.max_timesteps
        total = now.agent_steps + eta.remaining_steps
        eff = metrics.get("effectiveness")
        parts = [
            f"level {now.level + 1}/{len(self.levels)} {level.name} "
            f"{format_count(now.level_steps)}/{format_count(budget)} ({_share(now.level_steps, budget)})",
            f"run {format_count(now.agent_steps)}/{format_count(total)} ({_share(now.agent_steps, total)})",
            f"{_rate_text(eta.rate)}/s",
            f"success {format_percent(metrics.get('success_rate'))}",
            f"eff {'-' if eff is None else f'{eff:.1f} %'}",
            f"{metrics.get('collisions', 0)} coll",
            f"{format_duration(now.wall_s)} elapsed",
            f"ETA <= {format_duration(eta.seconds)}",
        ]
        return " | ".join(parts)

    def __rich__(self) -> Group:
        """The live panel, redrawn twice a second (the elapsed time runs on between updates)."""
        now, metrics = self.now, self.metrics
        eta = self.eta or self.eta_clock.estimate(now)
        since = max(0.0, self.clock() - self.seen_at)
        level = self.levels[min(now.level, len(self.levels) - 1)]
        budget = level.promotion.max_timesteps
        total = now.agent_steps + eta.remaining_steps
        grid = Table.grid(padding=(0, 1))
        for justify in ("left", "left", "right", "right", "left"):
            grid.add_column(justify=justify)  # type: ignore[arg-type]
        grid.add_row(
            f"level {now.level + 1}/{len(self.levels)} {level.name}",
            ProgressBar(total=max(budget, 1), completed=min(now.level_steps, budget), width=30),
            f"{now.level_steps:,} / {budget:,}",
            _share(now.level_steps, budget),
            f"success {format_percent(metrics.get('success_rate'))} "
            f"(promotes at {format_percent(level.promotion.success_rate)})",
        )
        grid.add_row(
            "curriculum",
            ProgressBar(total=max(total, 1), completed=now.agent_steps, width=30),
            f"{now.agent_steps:,} / {total:,}",
            _share(now.agent_steps, total),
            f"{_rate_text(eta.rate)} agent-steps/s",
        )
        eff = metrics.get("effectiveness")
        ends = ", ".join(
            f"{k.split('/', 1)[1]} {v}" for k, v in metrics.items() if k.startswith("endings/") and v
        )
        seconds = None if eta.seconds is None else max(0.0, eta.seconds - since)
        lines = [
            Text(f"herdctl train  {self.run_path}", style="bold"),
            grid,
            Text(
                f"elapsed {format_duration(now.wall_s + since)}  ETA <= {format_duration(seconds)}  "
                f"({eta.assumes()})"
            ),
            Text(
                f"final effectiveness {'-' if eff is None else f'{eff:.1f} %'}  episodes "
                f"{metrics.get('episodes', 0)}  collisions {metrics.get('collisions', 0)}"
                + (f"  endings: {ends}" if ends else "")
            ),
        ]
        rewards = [(k.split("/", 1)[1], v) for k, v in metrics.items() if k.startswith("reward/")]
        if rewards:
            terms = Table.grid(padding=(0, 2))
            for _ in range(3):
                terms.add_column()
                terms.add_column(justify="right")
            for i in range(0, len(rewards), 3):
                row: list[str] = []
                for name, value in rewards[i : i + 3]:
                    row += [name, f"{value:+.4f}"]
                terms.add_row(*row)
            lines += [Text("reward terms per agent-step:"), terms]
        if self.status:
            lines.append(Text(self.status, style="italic"))
        return Group(*lines)


def cycle_rate(a: Snapshot, b: Snapshot) -> float | None:
    """Agent-steps per training second from ``a`` to ``b``, evaluations excluded; both should be rollout
    boundaries, so that the agent-steps and the seconds span the same whole PPO cycles.

    :param a: the earlier snapshot.
    :param b: the later one.
    :return: the rate in agent-steps/s, or None when no agent-step or no second lies between them.
    """
    steps = b.agent_steps - a.agent_steps
    seconds = (b.wall_s - a.wall_s) - (b.evals_wall_s - a.evals_wall_s)
    return steps / seconds if steps > 0 and seconds > 0 else None


def _rate_text(rate: float | None) -> str:
    return "-" if rate is None else format_count(rate)


def _share(done: float, total: float) -> str:
    return f"{100.0 * done / total:.0f} %" if total > 0 else "-"


def _after_level(now: Snapshot) -> tuple[int, float, float, int]:
    return now.agent_steps, now.wall_s, now.evals_wall_s, now.evals
