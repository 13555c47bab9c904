"""An SB3 logger output that sends every ``logger.dump`` to an MCAP log as one metrics message.

Kept apart from :mod:`herdctl.tracking` because it imports Stable-Baselines3 (and so torch)::

    from stable_baselines3.common.logger import Logger, make_output_format
    log = McapLogWriter(run.log_path())
    model.set_logger(Logger(str(run.logs_dir), [make_output_format("stdout", ""), McapKVWriter(log)]))
"""

from __future__ import annotations

import numbers
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from stable_baselines3.common.logger import CSVOutputFormat, KVWriter, Logger, make_output_format

from herdctl.tracking.formats import TRAIN_SB3
from herdctl.tracking.mcap_log import McapLogWriter
from herdctl.tracking.metric_names import sanitize_metric_name

FORMAT_NAME = "mcap"
# SB3's logger keys that count VecEnv slots, padded ones included (herdctl counts agent-steps instead).
SLOT_COUNTERS = ("time/total_timesteps", "time/fps")


class McapKVWriter(KVWriter):
    """Writes SB3 logger dumps to ``topic`` of an open :class:`McapLogWriter`.

    Each dump becomes one message: numbers and booleans under their SB3 names (``train/value_loss`` is
    written as ``train.value_loss``; other characters become ``_``), plus ``step`` (the dump's timestep),
    at :meth:`McapLogWriter.elapsed_s`. Values that are not numbers (videos, figures, images, hparams, text)
    and keys excluded for ``"mcap"`` are skipped. The MCAP writer belongs to the caller: :meth:`close` leaves
    it open.

    With ``agent_steps`` (herdctl's trainer), each message counts agent-steps instead: ``agent_steps`` from
    that callable replaces ``step``, and SB3's counters of padded VecEnv slots (``time/total_timesteps``,
    ``time/fps``) are left out, so that no count of empty slots reaches the log.

    :param log: the MCAP writer.
    :param topic: the metrics topic.
    :param agent_steps: the run's agent-steps now, or None (write SB3's ``step``).
    """

    def __init__(
        self, log: McapLogWriter, topic: str = TRAIN_SB3, agent_steps: Callable[[], int] | None = None
    ) -> None:
        self.log = log
        self.topic = topic
        self.agent_steps = agent_steps

    def write(
        self, key_values: dict[str, Any], key_excluded: dict[str, tuple[str, ...]], step: int = 0
    ) -> None:
        if self.agent_steps is None:
            metrics: dict[str, Any] = {"step": int(step)}
        else:
            metrics = {"agent_steps": int(self.agent_steps())}
        for key, value in key_values.items():
            excluded = key_excluded.get(key) or ()
            if FORMAT_NAME in excluded:
                continue
            if self.agent_steps is not None and key in SLOT_COUNTERS:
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


# SB3's own output formats that herdctl's metrics can also go to (stable_baselines3.common.logger), beside
# the MCAP log, which is always written (herdctl report reads it).
LOG_FORMATS: tuple[str, ...] = ("mcap", "tensorboard", "csv", "stdout")


class SB3Outputs:
    """herdctl's metrics in SB3's own output formats: ``tensorboard`` (event files in ``folder/tensorboard``,
    what ``tensorboard --logdir runs`` finds), ``csv`` (``folder/<topic><suffix>.csv``, one file per topic
    and attempt) and ``stdout`` (SB3's key-value table). ``mcap`` in ``formats`` is the MCAP log, written
    elsewhere; with no other format this writes nothing.

    Each :meth:`write` is one row at ``step`` (herdctl writes agent-steps, never SB3's padded
    ``num_timesteps``): numbers and booleans under ``<topic>/<key>``, or ``<key>`` where the key has a
    namespace already (``reward/centroid``, ``loss/value_loss``; TensorBoard groups by it), unless asked
    otherwise; strings, lists and None are left out.

    :param formats: names from :data:`LOG_FORMATS`.
    :param folder: the run's ``logs`` folder.
    :param suffix: of the CSV files (``-2`` for a run's second attempt, so no attempt overwrites another's).
    """

    def __init__(self, formats: tuple[str, ...] | list[str], folder: str | Path, suffix: str = "") -> None:
        unknown = [f for f in formats if f not in LOG_FORMATS]
        if unknown:
            raise ValueError(f"log format {unknown[0]!r} is unknown: allowed {', '.join(LOG_FORMATS)}")
        self.folder = Path(folder)
        self.suffix = suffix
        self.csv = "csv" in formats
        self.shared: list[KVWriter] = []  # one TensorBoard writer and one stdout table for every topic
        if "tensorboard" in formats:
            self.shared.append(make_output_format("tensorboard", str(self.folder / "tensorboard")))
        if "stdout" in formats:
            self.shared.append(make_output_format("stdout", str(self.folder)))
        self._loggers: dict[str, Logger] = {}

    @property
    def enabled(self) -> bool:
        return bool(self.shared) or self.csv

    def _logger(self, topic: str) -> Logger:
        logger = self._loggers.get(topic)
        if logger is None:
            outputs = list(self.shared)
            if self.csv:
                self.folder.mkdir(parents=True, exist_ok=True)
                outputs.append(CSVOutputFormat(str(self.folder / f"{topic}{self.suffix}.csv")))
            logger = self._loggers[topic] = Logger(str(self.folder), outputs)
        return logger

    def write(self, topic: str, metrics: dict[str, Any], step: int, keep_namespaces: bool = True) -> None:
        """One row of ``metrics`` (flat, or nested mappings joined with ``/``) at ``step``; with
        ``keep_namespaces`` false every key goes under ``<topic>/`` (``eval/drones_8/effectiveness``)."""
        if not self.enabled:
            return
        logger = self._logger(topic)
        for key, value in _flat(metrics):
            number = _number(value)
            if number is not None:
                logger.record(key if keep_namespaces and "/" in key else f"{topic}/{key}", number)
        logger.dump(int(step))

    def close(self) -> None:
        closed: set[int] = set()
        for logger in self._loggers.values():
            for output in logger.output_formats:
                if id(output) not in closed:
                    closed.add(id(output))
                    output.close()
        for output in self.shared:
            if id(output) not in closed:
                output.close()
        self._loggers.clear()

    def __enter__(self) -> SB3Outputs:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _flat(metrics: dict[str, Any], prefix: str = "") -> list[tuple[str, Any]]:
    out: list[tuple[str, Any]] = []
    for key, value in metrics.items():
        name = f"{prefix}{key}"
        if isinstance(value, dict):
            out += _flat(value, f"{name}/")
        else:
            out.append((name, value))
    return out
