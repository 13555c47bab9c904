"""numba's ``njit`` as herdctl's compiled loops use it: cached on disk where a cache folder is writable.

The safety shield's step (:mod:`herdctl.world.shield_kernel`), its least-relaxation solver
(:mod:`herdctl.world.polytope_kernel`), the world's per-pair loops (:mod:`herdctl.world.step_kernel`) and
the winding number (:mod:`herdctl.metrics`) are compiled on first use. numba's ``cache=True`` keeps the
machine code next to the source, or in the user's cache folder where that is read-only (an installed
wheel); where no cache folder is writable numba raises at decoration, and the loop is compiled in memory,
once per process.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable
from typing import Any

from numba import njit

_uncached: list[str] = []  # the functions numba found no writable cache folder for


def compiled(function: Callable[..., Any]) -> Callable[..., Any]:
    """``function`` compiled by ``njit``: cached on disk where a cache folder is writable, else in memory;
    the first function compiled in memory warns, once.

    :param function: a function numba can compile in nopython mode.
    :return: the compiled function (a numba dispatcher).
    """
    options = {"nogil": True, "error_model": "numpy"}  # numpy: x / 0 is inf or nan, as in NumPy
    try:
        return njit(cache=True, **options)(function)
    except RuntimeError as error:  # "cannot cache function ...: no locator available for file ..."
        if not _uncached:
            warnings.warn(
                f"herdctl: no writable cache folder for numba ({error}); herdctl's compiled loops are "
                "compiled in memory, once per process (set NUMBA_CACHE_DIR to a writable folder to keep "
                "them)",
                stacklevel=2,
            )
        _uncached.append(function.__name__)
        return njit(cache=False, **options)(function)
