"""Compact JSON encoding shared by the MCAP writer and the Foxglove messages."""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from typing import Any

import numpy as np


def _json_default(obj: Any) -> Any:
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, np.generic):
        return obj.item()
    raise TypeError(f"{type(obj).__name__} is not JSON serialisable")


def finite(value: Any) -> Any:
    """``value`` with NaN and infinities replaced by None (JSON has no such numbers)."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, Mapping):
        return {k: finite(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [finite(v) for v in value]
    if isinstance(value, (np.ndarray, np.generic)):
        return finite(value.tolist())
    return value


def encode_json(message: Any) -> bytes:
    """Compact UTF-8 JSON of ``message``; NumPy values become numbers and lists, NaN and inf become null.

    :raises TypeError: a value that is not JSON (nor a NumPy number or array).
    """
    try:
        text = json.dumps(message, separators=(",", ":"), allow_nan=False, default=_json_default)
    except ValueError:
        text = json.dumps(finite(message), separators=(",", ":"), allow_nan=False, default=_json_default)
    return text.encode()
