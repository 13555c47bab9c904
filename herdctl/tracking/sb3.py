"""An SB3 logger output that sends every ``logger.dump`` to an MCAP log as one metrics message.

Kept apart from :mod:`herdctl.tracking` because it imports Stable-Baselines3 (and so torch)::

    from stable_baselines3.common.logger import Logger, make_output_format
    log = McapLogWriter(run.log_path())
    model.set_logger(Logger(str(run.logs_dir), [make_output_format("stdout", ""), McapKVWriter(log)]))
"""

from __future__ import annotations

import numbers
from typing import Any

import numpy as np
from stable_baselines3.common.logger import KVWriter

from herdctl.tracking.formats import TRAIN_SB3
from herdctl.tracking.mcap_log import McapLogWriter, sanitize_metric_name

FORMAT_NAME = "mcap"


class McapKVWriter(KVWriter):
    """Writes SB3 logger dumps to ``topic`` of an open :class:`McapLogWriter`.

    Each dump becomes one message: numbers and booleans under their SB3 names (``train/value_loss`` is
    written as ``train.value_loss``; other characters become ``_``), plus ``step`` (the dump's timestep),
    at :meth:`McapLogWriter.elapsed_s`. Values that are not numbers (videos, figures, images, hparams, text)
    and keys excluded for ``"mcap"`` are skipped. The MCAP writer belongs to the caller: :meth:`close` leaves
    it open.

    :param log: the MCAP writer.
    :param topic: the metrics topic.
    """

    def __init__(self, log: McapLogWriter, topic: str = TRAIN_SB3) -> None:
        self.log = log
        self.topic = topic

    def write(
        self, key_values: dict[str, Any], key_excluded: dict[str, tuple[str, ...]], step: int = 0
    ) -> None:
        metrics: dict[str, Any] = {"step": int(step)}
        for key, value in key_values.items():
            excluded = key_excluded.get(key) or ()
            if FORMAT_NAME in excluded:
                continue
            number = _number(value)
            if number is not None:
                metrics[sanitize_metric_name(key)] = number
        self.log.write_metrics(self.topic, metrics, self.log.elapsed_s())

    def close(self) -> None:
        """Nothing to do: the MCAP writer is closed by its owner."""


def _number(value: Any) -> float | int | bool | None:
    """A plain number of ``value`` (NumPy and torch one-element values included), or None."""
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, numbers.Integral):
        return int(value)
    if isinstance(value, numbers.Real):
        return float(value)
    item = getattr(value, "item", None)
    if callable(item):
        try:
            value = item()  # raises for arrays and tensors of more than one element
        except (TypeError, ValueError, RuntimeError):
            return None
        return None if hasattr(value, "item") else _number(value)
    return None
