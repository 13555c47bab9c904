"""What a person sees while ``herdctl eval`` runs: episodes done of the total per drone count and overall,
elapsed time and an ETA, as live bars on a terminal and as one compact line every few seconds elsewhere (a
pipe, a log file), on stderr so that stdout keeps the summary table (:func:`print_summary`).

Work is counted in episode-steps (episodes x control steps): a batch's share is its episodes times its time
limit, so the ETA assumes every episode left runs to its time limit (those that end sooner make it shorter).
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable, Sequence
from types import TracebackType
from typing import Any, TextIO

from rich.console import Console
from rich.progress import BarColumn, Progress, TaskID, TextColumn, TimeElapsedColumn
from rich.table import Table

from herdctl.progress import Ticker, format_duration, live_display
from herdctl.protocol.play import BatchProgress


class EvalProgress:
    """Progress of one controller's evaluation over its drone counts.

    :param controller: the controller's name.
    :param drone_counts: the counts, in the order they are played.
    :param episodes: episodes per count.
    :param horizon: control steps of an episode's time limit.
    :param mode: ``auto`` (live on a terminal), ``live`` or ``plain``.
    :param interval_s: seconds between plain lines.
    :param stream: where plain lines go (default: stderr).
    :param console: where live bars draw (default: stderr).
    :param clock: seconds, monotonic (tests pass their own).
    """

    def __init__(
        self,
        controller: str,
        drone_counts: Sequence[int],
        episodes: int,
        horizon: int,
        mode: str = "auto",
        interval_s: float = 5.0,
        stream: TextIO | None = None,
        console: Console | None = None,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.controller = controller
        self.counts = list(drone_counts)
        self.episodes = int(episodes)
        self.horizon = max(1, int(horizon))
        self.stream = stream if stream is not None else sys.stderr
        self.console = console or Console(stderr=True)
        self.live = live_display(mode, self.console.file if console is not None else sys.stderr)
        self.ticker = Ticker(interval_s, clock)
        self.clock = clock
        self.started = clock()
        self.done = dict.fromkeys(self.counts, 0)  # episodes finished per count (whole batches)
        self.current: BatchProgress | None = None
        self._progress: Progress | None = None
        self._tasks: dict[int, TaskID] = {}

    @property
    def total(self) -> int:
        return self.episodes * len(self.counts)

    def __enter__(self) -> EvalProgress:
        if self.live:
            self._progress = Progress(
                TextColumn("{task.description}"),
                BarColumn(),
                TextColumn("{task.fields[episodes]}"),
                TimeElapsedColumn(),
                TextColumn("ETA {task.fields[eta]}"),
                console=self.console,
                transient=True,
            )
            self._progress.__enter__()
            for count in self.counts:
                self._tasks[count] = self._progress.add_task(
                    f"eval {self.controller}, {count} drones",
                    total=self.episodes * self.horizon,
                    episodes=f"0/{self.episodes} episodes",
                    eta="-",
                )
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        if self._progress is not None:
            self._progress.__exit__(exc_type, exc, tb)
            self._progress = None

    def fraction(self) -> float:
        """Share of the evaluation's episode-steps played (finished batches whole, the current one so far)."""
        work = sum(self.done.values()) * self.horizon
        if self.current is not None:
            work += self.current.size * self.current.step
        return min(1.0, work / (self.total * self.horizon)) if self.total else 1.0

    def eta_s(self) -> float | None:
        f, elapsed = self.fraction(), self.clock() - self.started
        return elapsed * (1.0 - f) / f if f > 0 else None

    def step(self, now: BatchProgress) -> None:
        """After every step of a batch (:func:`herdctl.protocol.play.run_protocol`'s ``progress``)."""
        self.current = now
        if now.ended == now.size or now.step >= now.horizon:
            self.done[now.drone_count] += now.size
            self.current = None
        if self._progress is not None:
            count = now.drone_count
            done = self.done[count] + (now.ended if self.current is not None else 0)
            played = self.done[count] * self.horizon + (now.size * now.step if self.current else 0)
            self._progress.update(
                self._tasks[count],
                completed=played,
                episodes=f"{done}/{self.episodes} episodes",
                eta=format_duration(self.eta_s()),
            )
        elif self.ticker.due() or self.current is None:
            print(self.line(now), file=self.stream, flush=True)

    def line(self, now: BatchProgress) -> str:
        """E.g. ``eval cbf: 8 drones 37/100 episodes (batch at 40.0 of 80 s) | all 237/500 (47 %) | 0:35
        elapsed | ETA 0:39``."""
        count = now.drone_count
        in_batch = now.ended if self.current is not None else 0
        done_here = self.done[count] + in_batch
        parts = [f"eval {self.controller}: {count} drones {done_here}/{self.episodes} episodes"]
        if self.current is not None:
            parts[0] += f" (batch of {now.size} at step {now.step:,}/{now.horizon:,})"
        all_done = sum(self.done.values()) + in_batch
        parts += [
            f"all {all_done}/{self.total} episodes ({100.0 * self.fraction():.0f} %)",
            f"{format_duration(self.clock() - self.started)} elapsed",
            f"ETA {format_duration(self.eta_s())}",
        ]
        return " | ".join(parts)


# The columns that name a summary row's group, in both of print_summary's tables.
_GROUP_COLUMNS = ("controller", "cows", "drones", "episodes")


def _group_cells(r: dict[str, Any]) -> list[str]:
    """A summary row's group: its controller, herd size, drone count and episodes (:data:`_GROUP_COLUMNS`)."""
    return [r["controller"], str(r.get("herd_size", "-")), str(r["drone_count"]), str(r["episodes"])]


def print_summary(summary: list[dict[str, Any]], console: Console) -> None:
    """The summary's table per drone count (and herd size), and the drive task's where it was played."""
    shields = sorted({str(r["shield"]) for r in summary if "shield" in r})
    title = "herdctl eval: final effectiveness (%) per drone count"
    table = Table(title=f"{title}, shield={','.join(shields)}" if shields else title)
    columns = (*_GROUP_COLUMNS, "mean", "median", "q1", "q3", "collisions", "unsafe")
    for col in (*columns, "closest m", "shielded", "infeasible"):
        table.add_column(col, justify="right")
    for r in summary:
        table.add_row(
            *_group_cells(r),
            f"{r['effectiveness_mean']:.1f}",
            f"{r['effectiveness_median']:.1f}",
            f"{r['effectiveness_q1']:.1f}",
            f"{r['effectiveness_q3']:.1f}",
            str(r["collisions"]),
            str(r["unsafe_episodes"]),
            f"{r['min_drone_distance']:.2f}/{r['min_cow_distance']:.2f}",
            f"{r['interventions_mean']:.0f}" if "interventions_mean" in r else "-",
            str(r.get("infeasible_steps", "-")),
        )
    console.print(table)
    console.print(
        "closest m: drone-drone/drone-cow; shielded: mean steps per episode in which the shield changed a "
        "command; infeasible: steps with an infeasible shield QP, all episodes"
    )
    drive = [r for r in summary if "goal_80_rate" in r]
    if drive:
        table = Table(title="task=drive: the herd in the goal paddock")
        for col in (*_GROUP_COLUMNS, ">=80 % in", ">=90 % in", "in at end %"):
            table.add_column(col, justify="right")
        for col in ("t90 median s", "strays", "peak cow m/s"):
            table.add_column(col, justify="right")
        for r in drive:
            t90 = r["goal_time_90_median_s"]
            table.add_row(
                *_group_cells(r),
                f"{100 * r['goal_80_rate']:.0f} %",
                f"{100 * r['goal_90_rate']:.0f} %",
                f"{100 * r['goal_fraction_final_mean']:.1f}",
                "-" if t90 is None else f"{t90:.1f}",
                f"{r['stray_cows_mean']:.2f}",
                f"{r['max_cow_speed_max']:.2f}",
            )
        console.print(table)
