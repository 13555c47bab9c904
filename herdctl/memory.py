"""Memory: how much a job's big arrays will take, how much this machine has free, and the one-line refusal
of a job that would not fit.

A job (a training run, an evaluation) adds up the estimates of its parts (:class:`MemoryEstimate`) before it
builds anything, and :func:`require_memory` refuses it, with the estimate and the limit, if it exceeds the
limit: the top-level config key ``memory_limit_gb``, else the memory this machine has available now (Linux's
``MemAvailable``).
"""

from __future__ import annotations

import os
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

from herdctl.errors import ConfigError

GIB = 1024**3
LIMIT_KEY = "memory_limit_gb"
# What a herdctl process holds before its arrays: Python, NumPy, torch and SB3 imported (a smoke training's
# resident size before its first world, about 0.6 GB on this project's reference machine).
PROCESS_BASE = 0.6e9


@dataclass(frozen=True)
class MemoryEstimate:
    """Estimated bytes of a job's big arrays, by part (e.g. ``("rollout buffer", 3.1e9)``)."""

    parts: tuple[tuple[str, float], ...]

    @property
    def total(self) -> float:
        """Bytes in all."""
        return float(sum(size for _, size in self.parts))

    def __add__(self, other: MemoryEstimate) -> MemoryEstimate:
        return MemoryEstimate(self.parts + other.parts)

    def describe(self, largest: int = 3) -> str:
        """The largest parts, e.g. ``"rollout buffer 30.1 GiB, slot observations 1.2 GiB"``."""
        ranked = sorted(self.parts, key=lambda part: -part[1])[:largest]
        return ", ".join(f"{name} {gib(size)}" for name, size in ranked)


def gib(size: float) -> str:
    """``size`` bytes in GiB, to 3 significant digits (``"0.0123 GiB"``, ``"157 GiB"``)."""
    return f"{size / GIB:.3g} GiB"


def array_bytes(*shape: int, itemsize: int = 8) -> float:
    """Bytes of an array of ``shape`` (float64 by default)."""
    total = float(itemsize)
    for n in shape:
        total *= n
    return total


def available_bytes() -> int | None:
    """Memory this machine can give a new job now: ``MemAvailable`` of ``/proc/meminfo`` (Linux), else the
    free physical pages; None where neither can be read."""
    try:
        with open("/proc/meminfo", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return int(os.sysconf("SC_AVPHYS_PAGES")) * int(os.sysconf("SC_PAGE_SIZE"))
    except (OSError, ValueError, AttributeError):
        return None


def memory_limit(config: dict[str, Any]) -> tuple[float | None, str]:
    """The limit in bytes and where it comes from: ``memory_limit_gb`` if the config sets it, else the
    available memory (None: unknown, no limit)."""
    value = config.get(LIMIT_KEY)
    if value is not None:
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not value > 0:
            raise ConfigError(f"{LIMIT_KEY}={value!r} is out of range: allowed a number of GiB > 0, or null")
        return float(value) * GIB, f"{LIMIT_KEY}={value}"
    free = available_bytes()
    return (None, "unknown") if free is None else (float(free), "available on this machine")


def require_memory(estimate: MemoryEstimate, what: str, config: dict[str, Any], fixes: Iterable[str]) -> None:
    """Raise :class:`ConfigError`, in one line with the estimate and the limit, if ``estimate`` exceeds the
    job's memory limit (:func:`memory_limit`).

    :param estimate: the job's arrays.
    :param what: the job, e.g. ``"this training run"``.
    :param config: the composed config (for ``memory_limit_gb``).
    :param fixes: config keys that shrink the job, e.g. ``("env.cattle.count", "algo.n_worlds")``.
    """
    limit, source = memory_limit(config)
    if limit is None or estimate.total <= limit:
        return
    keys = ", ".join(fixes)
    raise ConfigError(
        f"{what} needs an estimated {gib(estimate.total)} of memory ({estimate.describe()}), more than "
        f"the limit of {gib(limit)} ({source}): lower {keys}, or set {LIMIT_KEY}=<GiB> to override"
    )
