"""Reading the report's MCAP logs, damaged ones included: a topic's messages, the messages per topic, and
an episode's recorded scene as arrays.

An MCAP file cut short (the writing process was killed) is read up to its last whole chunk and listed in
:attr:`LogFile.problem`.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import NamedTuple

import numpy as np
from mcap.exceptions import McapError
from mcap.reader import SeekingReader

from herdctl.report.errors import ReportInputError
from herdctl.tracking import LoggedMessage, McapLogReader, scene_positions
from herdctl.tracking.errors import TrackingError
from herdctl.tracking.mcap_reader import MCAP_MAGIC

_SUMMARY_ERRORS = (McapError, ValueError, KeyError, IndexError, EOFError, RuntimeError, OSError)


class LogFile(NamedTuple):
    """How an MCAP file read.

    :param path: the file.
    :param complete: whether it was whole; ``False``: cut short, read up to its last whole chunk.
    :param problem: why it is incomplete (names the file and the byte), else ``None``.
    :param messages: messages recovered from it (of the topics the report read).
    """

    path: Path
    complete: bool
    problem: str | None
    messages: int


def read_messages(path: Path, topics: str | Sequence[str]) -> tuple[list[LoggedMessage], LogFile]:
    """The messages of ``topics`` in ``path`` and how the file read; a damaged file gives what it holds."""
    try:
        reader = McapLogReader(path)
        messages = reader.read(topics)
    except TrackingError as exc:
        raise ReportInputError(f"cannot read {path}: {exc}") from exc
    return messages, LogFile(path, bool(reader.complete), reader.problem, len(messages))


def log_topics(path: Path) -> dict[str, int]:
    """Messages per topic: from the file's summary when it is whole, else by reading what it holds."""
    with open(path, "rb") as fh:
        fh.seek(0, 2)
        size = fh.tell()
        summary = None
        if size >= 2 * len(MCAP_MAGIC):
            fh.seek(-len(MCAP_MAGIC), 2)
            if fh.read(len(MCAP_MAGIC)) == MCAP_MAGIC:
                fh.seek(0)
                try:
                    summary = SeekingReader(fh).get_summary()
                except _SUMMARY_ERRORS:
                    summary = None
    if summary is not None and summary.statistics is not None:
        counts = summary.statistics.channel_message_counts
        return {ch.topic: counts.get(cid, 0) for cid, ch in summary.channels.items()}
    try:
        return McapLogReader(path).topic_counts()
    except TrackingError as exc:
        raise ReportInputError(f"cannot read {path}: {exc}") from exc


class SceneFrames(NamedTuple):
    """An episode's recorded positions.

    :param times: ``(T,)`` seconds since the first frame.
    :param drones: ``(T, D, 2)`` drone positions, m.
    :param cows: ``(T, C, 2)`` cow positions, m.
    """

    times: np.ndarray
    drones: np.ndarray
    cows: np.ndarray


def scene_frames(messages: Sequence[LoggedMessage], source: str = "scene") -> SceneFrames:
    """Stack ``foxglove.SceneUpdate`` messages of one episode into arrays.

    :raises ReportInputError: no messages, or frames with differing numbers of drones or cows.
    """
    if not messages:
        raise ReportInputError(f"{source} has no scene messages")
    positions = [scene_positions(m.data) for m in messages]
    shapes = {(p.drones.shape, p.cows.shape) for p in positions}
    if len(shapes) > 1:
        raise ReportInputError(
            f"{source} mixes frames of different sizes {sorted(shapes)}: expected one drone and cow count"
        )
    times = np.array([m.log_time_ns for m in messages], dtype=float) / 1e9
    return SceneFrames(
        times - times[0],
        np.stack([p.drones for p in positions]),
        np.stack([p.cows for p in positions]),
    )


def read_scene(path: Path, topic: str) -> tuple[SceneFrames, LogFile]:
    """The frames of one scene topic."""
    messages, log = read_messages(path, topic)
    try:
        return scene_frames(messages, f"{path} topic {topic}"), log
    except TrackingError as exc:
        raise ReportInputError(f"{path} topic {topic}: {exc}") from exc
