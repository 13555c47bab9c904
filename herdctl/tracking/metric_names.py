"""Metric names as SB3 and CleanRL write them (``/``-separated: ``reward/centroid``) and the nested
mappings MCAP's JSON messages hold (``{"reward": {"centroid": ...}}``), so that Foxglove plots them as
``/train/metrics.reward.centroid``."""

from __future__ import annotations

import functools
import re
from collections.abc import Mapping
from typing import Any

from herdctl.tracking.errors import McapLogError

_NAME_PART = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")


@functools.lru_cache(maxsize=4096)
def _name_parts(name: str) -> tuple[str, ...]:
    parts = tuple(name.split("/"))
    for part in parts:
        if not _NAME_PART.fullmatch(part):
            raise McapLogError(
                f"metric name {name!r} is not allowed: use '/'-separated parts of letters, digits and '_', "
                "each starting with a letter or '_' (e.g. 'reward/centroid')"
            )
    return parts


_SCALARS = (float, int, bool, str, type(None))
_NOT_NAME_CHARS = re.compile(r"[^A-Za-z0-9_/]")


def sanitize_metric_name(name: str) -> str:
    """A metric name :func:`nest_metrics` accepts: other characters become ``_``, empty parts are dropped,
    and a part starting with a digit gets a leading ``_``: ``"eval/success rate@8"`` becomes
    ``"eval/success_rate_8"``.
    """
    parts = [p for p in _NOT_NAME_CHARS.sub("_", str(name)).split("/") if p]
    return "/".join(p if not p[0].isdigit() else f"_{p}" for p in parts) or "_"


def nest_metrics(metrics: Mapping[str, Any]) -> dict[str, Any]:
    """``{"a/b": 1, "c": 2}`` -> ``{"a": {"b": 1}, "c": 2}``; every name part must be an identifier.

    Values may be numbers (NumPy too), strings, booleans, None, arrays, or mappings (nested in turn).
    """
    nested: dict[str, Any] = {}
    for name, value in metrics.items():
        parts = _name_parts(str(name))
        node = nested
        for i in range(len(parts) - 1):
            child = node.setdefault(parts[i], {})
            if not isinstance(child, dict):
                raise McapLogError(f"metric {name!r} clashes with metric {'/'.join(parts[: i + 1])!r}")
            node = child
        if type(value) not in _SCALARS and isinstance(value, Mapping):
            value = nest_metrics(value)
        leaf = parts[-1]
        if leaf in node and (isinstance(node[leaf], dict) or isinstance(value, dict)):
            raise McapLogError(f"metric {name!r} clashes with another metric under {name!r}")
        node[leaf] = value
    return nested


def flatten_metrics(nested: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    """The inverse of :func:`nest_metrics`: ``{"a": {"b": 1}}`` -> ``{"a/b": 1}``."""
    flat: dict[str, Any] = {}
    for key, value in nested.items():
        name = f"{prefix}{key}"
        if isinstance(value, Mapping):
            flat.update(flatten_metrics(value, f"{name}/"))
        else:
            flat[name] = value
    return flat
