"""Progress a person reads while a long command runs: live on a terminal, a compact line every few seconds
elsewhere (a log file, a pipe, a batch job's output).

Shared by ``herdctl train`` (:mod:`herdctl.train.display`), ``herdctl eval`` and sweeps; it knows nothing
of what progresses. Durations read as ``1:02:03`` (``h:mm:ss``) or ``2:03`` (``m:ss``), counts of
agent-steps as ``1.23 M``.
"""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Callable
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from rich.console import Console

DISPLAY_MODES: tuple[str, ...] = ("auto", "live", "plain")
TABLE_WIDTH = 200  # columns of a table printed to anything but a terminal


def live_display(mode: str, stream: object | None = None) -> bool:
    """Whether a display in ``mode`` (``auto``, ``live`` or ``plain``) draws live: ``auto`` does when
    ``stream`` (default: stdout) is a terminal."""
    if mode not in DISPLAY_MODES:
        raise ValueError(f"display mode {mode!r} is unknown: allowed {', '.join(DISPLAY_MODES)}")
    if mode != "auto":
        return mode == "live"
    isatty = getattr(stream if stream is not None else sys.stdout, "isatty", None)
    return bool(isatty and isatty())


def table_console(stderr: bool = False) -> Console:
    """A console for tables: the terminal's width, or 200 columns when the output is not a terminal (a log
    file, a pipe, a CI job), where rich would otherwise squeeze a wide table into 80 columns and cut every
    heading to its first letters."""
    from rich.console import Console

    out = Console(stderr=stderr)
    return out if out.is_terminal else Console(stderr=stderr, width=TABLE_WIDTH)


def format_duration(seconds: float | None) -> str:
    """``0:07``, ``12:03``, ``1:02:03``, ``27:46:40``; ``-`` for None or a value that is not finite."""
    if seconds is None or not math.isfinite(seconds):
        return "-"
    total = max(0, int(round(seconds)))
    hours, rest = divmod(total, 3600)
    minutes, secs = divmod(rest, 60)
    return f"{hours}:{minutes:02d}:{secs:02d}" if hours else f"{minutes}:{secs:02d}"


def format_count(n: float) -> str:
    """A count at a glance: ``950``, ``12.3 k``, ``1.23 M``, ``110 M``."""
    n = float(n)
    for scale, unit in ((1e9, "G"), (1e6, "M"), (1e3, "k")):
        if abs(n) >= scale:
            value = n / scale
            return f"{value:.3g} {unit}" if value < 1000 else f"{value:,.0f} {unit}"
    return f"{n:,.0f}"


def format_percent(fraction: float | None, digits: int = 1) -> str:
    """A fraction in [0, 1] as a percentage with its sign: ``12.5 %``; ``-`` for None."""
    return "-" if fraction is None else f"{100.0 * fraction:.{digits}f} %"


class Ticker:
    """Says when a periodic line is due: the first call to :meth:`due` is, then one every ``interval_s``
    seconds (``clock``: seconds, monotonic; tests pass their own)."""

    def __init__(self, interval_s: float, clock: Callable[[], float] = time.monotonic) -> None:
        if not interval_s > 0:
            raise ValueError(f"interval_s={interval_s!r} is out of range: allowed > 0 s")
        self.interval_s = float(interval_s)
        self.clock = clock
        self._next: float | None = None

    def due(self) -> bool:
        now = self.clock()
        if self._next is not None and now < self._next:
            return False
        self._next = now + self.interval_s
        return True
