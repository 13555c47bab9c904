"""The paper's evaluation protocol (section 4.2): controllers played on a split's scenarios, and what each
episode scored.

:mod:`herdctl.protocol.play` plays the episodes (every drone count, the same scenarios for every
controller, in batches) and records their per-step series; :mod:`herdctl.protocol.episodes` turns a batch
into one row per episode (the columns of ``episodes.csv``, :data:`herdctl.tracking.formats.EPISODE_COLUMNS`)
and summarises the rows per controller and drone count. Training's periodic evaluation
(:mod:`herdctl.train.periodic_eval`) and ``herdctl eval`` (:mod:`herdctl.evaluate.command`) both play it, so
the package sits below both.
"""

from herdctl.protocol.episodes import episode_rows, summarise
from herdctl.protocol.play import SERIES, BatchResult, ControllerFactory, run_batch, run_protocol

__all__ = [
    "SERIES",
    "BatchResult",
    "ControllerFactory",
    "episode_rows",
    "run_batch",
    "run_protocol",
    "summarise",
]
