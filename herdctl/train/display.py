"""What a person sees while training runs: a live rich panel on a terminal, plain log lines elsewhere."""

from __future__ import annotations

import logging
import sys
from types import TracebackType
from typing import Any

from rich.console import Console
from rich.live import Live
from rich.table import Table

log = logging.getLogger("herdctl.train")


class TrainingDisplay:
    """Shows each update's metrics (level, agent-steps, steps/s, success rate, reward terms).

    Args:
        plan: the training plan (for the level count and names).
        mode: ``auto`` (live on a terminal, else plain), ``live`` or ``plain``.
    """

    def __init__(self, plan: Any, mode: str = "auto") -> None:
        self.levels = len(plan.curriculum.levels)
        self.live_mode = mode == "live" or (mode == "auto" and sys.stdout.isatty())
        self._live: Live | None = None

    def __enter__(self) -> TrainingDisplay:
        if self.live_mode:
            self._live = Live(self._table({}), console=Console(), refresh_per_second=2, transient=False)
            self._live.__enter__()
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        if self._live is not None:
            self._live.__exit__(exc_type, exc, tb)
            self._live = None

    def update(self, metrics: dict[str, Any]) -> None:
        if self._live is not None:
            self._live.update(self._table(metrics))
            return
        rewards = " ".join(
            f"{k.split('/', 1)[1]}={v:+.3f}" for k, v in metrics.items() if k.startswith("reward/")
        )
        eff = metrics.get("effectiveness")
        endings = ",".join(
            f"{k.split('/', 1)[1]}:{v}" for k, v in metrics.items() if k.startswith("endings/") and v
        )
        line = (
            f"level {metrics.get('level')}/{self.levels} {metrics.get('level_name')} "
            f"steps {metrics.get('agent_steps', 0):,} ({metrics.get('agent_steps_per_s', 0):,.0f}/s) "
            f"success {metrics.get('success_rate', 0):.2f} episodes {metrics.get('episodes', 0)} "
            f"collisions {metrics.get('collisions', 0)} endings [{endings}] "
            f"effectiveness {'-' if eff is None else f'{eff:.1f}%'} {rewards}"
        )
        log.info(line)

    def _table(self, metrics: dict[str, Any]) -> Table:
        table = Table(title="herdctl train", show_header=False)
        table.add_column("what")
        table.add_column("value", justify="right")
        eff = metrics.get("effectiveness")
        rows = [
            ("level", f"{metrics.get('level', '-')}/{self.levels} {metrics.get('level_name', '')}"),
            ("agent-steps", f"{metrics.get('agent_steps', 0):,}"),
            ("agent-steps/s", f"{metrics.get('agent_steps_per_s', 0):,.0f}"),
            ("success rate (window)", f"{metrics.get('success_rate', 0):.2f}"),
            ("episodes / collisions", f"{metrics.get('episodes', 0)} / {metrics.get('collisions', 0)}"),
            ("final effectiveness", "-" if eff is None else f"{eff:.1f} %"),
        ]
        rows += [
            (f"ended by {k.split('/', 1)[1]}", str(v)) for k, v in metrics.items() if k.startswith("endings/")
        ]
        rows += [(k, f"{v:+.4f}") for k, v in metrics.items() if k.startswith("reward/")]
        for name, value in rows:
            table.add_row(name, value)
        return table
