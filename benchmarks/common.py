"""Shared benchmark helpers: medians over repeats, printed as a rich table."""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable, Sequence

from rich.console import Console
from rich.table import Table


def median_rate(run: Callable[[], int], repeats: int = 5, warmup: int = 1) -> tuple[float, list[float]]:
    """Median of ``units / seconds`` over ``repeats`` calls of ``run`` (which returns the units done)."""
    for _ in range(warmup):
        run()
    rates = []
    for _ in range(repeats):
        start = time.perf_counter()
        units = run()
        rates.append(units / (time.perf_counter() - start))
    return statistics.median(rates), rates


def print_table(title: str, columns: Sequence[str], rows: Sequence[Sequence[object]]) -> None:
    table = Table(title=title)
    for col in columns:
        table.add_column(col)
    for row in rows:
        table.add_row(*(str(x) for x in row))
    Console(width=max(Console().width, 120)).print(table)
