"""MCAP logs written: per-update metrics and sampled episodes' trajectories, JSON-encoded, readable after a
crash.

Writing. :class:`McapLogWriter` writes zstd-compressed chunks of JSON messages. A chunk is closed and
handed to the operating system when it reaches ``chunk_size`` bytes or ``flush_interval_s`` seconds after
the previous one, whichever comes first, so a process that is killed loses at most that much (the header
and metadata are handed over as the writer opens, so a file is never left empty); closing the
writer (also on ``KeyboardInterrupt`` when used as a context manager) writes MCAP's summary so the file is
complete.

- Metrics: :meth:`McapLogWriter.write_metrics` takes flat, ``/``-separated names as SB3 and CleanRL use them
  (``{"reward/centroid": 0.4, "success_rate": 0.1}``) and writes them nested
  (``{"reward": {"centroid": 0.4}, ...}``), so Foxglove plots them as ``/train/metrics.reward.centroid``.
  The channel's JSON schema is taken from the first message; non-finite numbers are written as ``null``.
- Trajectories: :meth:`McapLogWriter.write_scene` writes one ``foxglove.SceneUpdate`` per step, built and
  protobuf-encoded by foxglove-sdk (:mod:`herdctl.tracking.foxglove`), which plays in Foxglove's 3D panel;
  :meth:`McapLogWriter.write_foxglove` writes any other foxglove-sdk message.
- Schemas are written once per file: channels of one schema (every episode's scene topic) share its record.
- Mirror: :meth:`McapLogWriter.mirror_to` sends every message written from then on to a second sink as well
  (the live view, :class:`herdctl.tracking.live.LiveView`), with the same topic, schema and log time.

Times. MCAP log times are nanoseconds; herdctl passes seconds. Convention: metrics at the seconds elapsed
since the writer opened (:meth:`McapLogWriter.elapsed_s`); an episode's steps at the episode's start on that
clock plus its simulated time, one topic per sampled episode (``/train/episodes/<n>/scene``), so playback
runs at simulated speed and each episode sits where it happened during training. An evaluation's log puts
each episode on a time segment of its own (:func:`herdctl.tracking.formats.episode_start_s`).

Reading is :mod:`herdctl.tracking.mcap_reader`; metric names and their nesting
:mod:`herdctl.tracking.metric_names`.
"""

from __future__ import annotations

import math
import os
import re
import time
from collections.abc import Callable, Mapping
from pathlib import Path
from types import TracebackType
from typing import IO, Any, NamedTuple, Protocol

import numpy as np
from foxglove import Schema as FoxgloveSchema
from mcap.writer import CompressionType, Writer

from herdctl._version import __version__
from herdctl.tracking._json import encode_json
from herdctl.tracking.errors import McapLogError
from herdctl.tracking.foxglove import SceneStyle, scene_update
from herdctl.tracking.metric_names import nest_metrics

# 256 KiB of JSON is about one second of a 28-agent scene at 60 Hz, or hours of per-update metrics.
DEFAULT_CHUNK_SIZE = 256 * 1024
DEFAULT_FLUSH_INTERVAL_S = 5.0
COMPRESSIONS = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4, "none": CompressionType.NONE}
# Bytes a Message record adds to its data inside a chunk: opcode, length, channel, sequence, two times.
_MESSAGE_OVERHEAD = 1 + 8 + 2 + 4 + 8 + 8
_TOPIC = re.compile(r"/[A-Za-z0-9_./-]*")


def seconds_to_ns(seconds: float) -> int:
    """A log time in integer nanoseconds from seconds (must be finite and >= 0)."""
    if not (isinstance(seconds, (int, float, np.number)) and math.isfinite(seconds) and seconds >= 0):
        raise McapLogError(f"log time {seconds!r} s is not allowed: expected a finite number of seconds >= 0")
    return int(round(float(seconds) * 1e9))


def json_schema_of(value: Any, title: str | None = None) -> dict[str, Any]:
    """A JSON schema describing ``value``'s structure: objects, numbers, booleans, strings, arrays."""
    schema: dict[str, Any]
    if isinstance(value, Mapping):
        schema = {"type": "object", "properties": {str(k): json_schema_of(v) for k, v in value.items()}}
    elif isinstance(value, (bool, np.bool_)):
        schema = {"type": "boolean"}
    elif isinstance(value, (int, float, np.number)):
        schema = {"type": "number"}
    elif isinstance(value, str):
        schema = {"type": "string"}
    elif isinstance(value, (list, tuple, np.ndarray)):
        items = list(value) if not isinstance(value, np.ndarray) else value.tolist()
        schema = {"type": "array", "items": json_schema_of(items[0]) if items else {}}
    else:
        schema = {}
    if title is not None:
        schema = {"title": title, **schema}
    return schema


def json_schema(schema: Mapping[str, Any], name: str | None = None) -> FoxgloveSchema:
    """A JSON schema as a schema record (``jsonschema`` encoding) named ``name``, else its ``title``."""
    title = name or str(schema.get("title") or "")
    if not title:
        raise McapLogError("a JSON schema needs a name: give name= or a 'title'")
    return FoxgloveSchema(name=title, encoding="jsonschema", data=encode_json(schema))


# -- writing ----------------------------------------------------------------------------------------------


class _Channel(NamedTuple):
    id: int
    schema_name: str
    schema: FoxgloveSchema
    message_encoding: str


class MessageSink(Protocol):
    """Where :meth:`McapLogWriter.mirror_to` sends a copy of each message (e.g. a live view)."""

    def log(
        self, topic: str, schema: FoxgloveSchema, message_encoding: str, data: bytes, log_time_ns: int
    ) -> None:
        """Send one encoded message of ``topic`` (``schema``: name, encoding and data of its schema)."""


class McapLogWriter:
    """Writes JSON messages to an MCAP file in small compressed chunks (see the module docstring).

    :param path: the file to write (e.g. ``run.log_path("train.mcap")``); its folder is made if missing.
    :param chunk_size: bytes of messages after which a chunk is closed and written out.
    :param flush_interval_s: seconds after which the open chunk is closed at the next message, so that a
        slow trickle of messages (metrics) reaches the disk too; ``None`` for size only.
    :param compression: ``"zstd"`` (default), ``"lz4"`` or ``"none"``.
    :param overwrite: replace an existing file; by default an existing file is an error.
    :param metadata: string key-values stored in the file as a ``herdctl`` metadata record (run id, seed...).
    :param clock: seconds, monotonic; replaced in tests.
    """

    def __init__(
        self,
        path: str | Path,
        *,
        chunk_size: int = DEFAULT_CHUNK_SIZE,
        flush_interval_s: float | None = DEFAULT_FLUSH_INTERVAL_S,
        compression: str = "zstd",
        overwrite: bool = False,
        metadata: Mapping[str, str] | None = None,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        if isinstance(chunk_size, bool) or not isinstance(chunk_size, int) or chunk_size < 1:
            raise McapLogError(f"chunk_size={chunk_size!r} is out of range: allowed an integer >= 1 byte")
        if flush_interval_s is not None and not (flush_interval_s > 0):
            raise McapLogError(
                f"flush_interval_s={flush_interval_s!r} is out of range: allowed > 0 s or None"
            )
        if compression not in COMPRESSIONS:
            raise McapLogError(f"compression={compression!r} is unknown: allowed {', '.join(COMPRESSIONS)}")
        if not hasattr(Writer, "flush"):
            raise McapLogError("herdctl needs mcap >= 1.6 (Writer.flush); upgrade the mcap package")
        self.path = Path(path)
        if self.path.exists() and not overwrite:
            raise McapLogError(f"{self.path} exists: choose another file name, or pass overwrite=True")
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._chunk_size = chunk_size
        self._flush_interval_s = flush_interval_s
        self._clock = clock
        self._file: IO[bytes] = open(self.path, "wb")  # closed in close()
        # The writer never closes a chunk by itself: chunks are closed here, by size or time, via flush().
        self._writer = Writer(self._file, chunk_size=2**62, compression=COMPRESSIONS[compression])
        self._writer.start(profile="", library=f"herdctl {__version__}")
        if metadata:
            self._writer.add_metadata("herdctl", {str(k): str(v) for k, v in metadata.items()})
        self._writer.flush()  # the header (and metadata) reach the OS at once: never a 0-byte file
        self._channels: dict[str, _Channel] = {}
        self._schemas: dict[tuple[str, str, bytes], int] = {}
        self._sequence: dict[int, int] = {}
        self._mirror: MessageSink | None = None
        self._pending = 0
        self._opened_at = clock()
        self._last_flush = self._opened_at
        self._closed = False
        self.messages_written = 0

    # -- channels ------------------------------------------------------------------------------------

    @property
    def topics(self) -> tuple[str, ...]:
        """The topics registered so far."""
        return tuple(self._channels)

    def register_json_channel(
        self, topic: str, schema: Mapping[str, Any], schema_name: str | None = None
    ) -> None:
        """Declare a topic of JSON messages described by a JSON ``schema``.

        :param topic: e.g. ``/train/metrics``: starts with ``/``; letters, digits, ``_``, ``.``, ``-``, ``/``.
        :param schema: the JSON schema of its messages.
        :param schema_name: the schema's name (Foxglove recognises e.g. ``foxglove.SceneUpdate``); default
            the schema's ``title``, else the topic.

        Registering a topic again with the same schema name does nothing; with another it is an error.
        """
        name = schema_name or str(schema.get("title") or topic)
        existing = self._channels.get(topic)
        if existing is not None and existing.schema_name == name:
            return  # registered already: the schema is not encoded again
        self._register(topic, json_schema(schema, name), "json")

    def register_foxglove_channel(self, topic: str, message_type: type) -> None:
        """Declare a topic of one foxglove-sdk message type (e.g. :class:`foxglove.messages.SceneUpdate`),
        protobuf-encoded with the schema the SDK ships (``message_type.get_schema()``).

        Registering a topic again with the same type does nothing; with another it is an error.
        """
        existing = self._channels.get(topic)
        if existing is not None and existing.schema_name == f"foxglove.{message_type.__name__}":
            return
        self._register(topic, message_type.get_schema(), "protobuf")

    def _register(self, topic: str, schema: FoxgloveSchema, message_encoding: str) -> None:
        self._check_open()
        existing = self._channels.get(topic)
        if existing is not None:
            if existing.schema_name != schema.name:
                raise McapLogError(
                    f"topic {topic} is registered with schema {existing.schema_name}: "
                    f"cannot register it as {schema.name}"
                )
            return
        if not isinstance(topic, str) or not _TOPIC.fullmatch(topic):
            raise McapLogError(
                f"topic {topic!r} is not allowed: start with '/' and use letters, digits, '_', '.', '-', '/'"
            )
        key = (schema.name, schema.encoding, schema.data)
        schema_id = self._schemas.get(key)
        if schema_id is None:  # one schema record per file, however many channels use it
            schema_id = self._writer.register_schema(
                name=schema.name, encoding=schema.encoding, data=schema.data
            )
            self._schemas[key] = schema_id
        channel_id = self._writer.register_channel(
            topic=topic, message_encoding=message_encoding, schema_id=schema_id
        )
        self._channels[topic] = _Channel(channel_id, schema.name, schema, message_encoding)
        self._sequence[channel_id] = 0

    # -- messages ------------------------------------------------------------------------------------

    def write(self, topic: str, message: Any, log_time_s: float) -> None:
        """Write one JSON message (a mapping, or anything :func:`encode_json` takes) on a registered topic."""
        self._check_open()
        channel = self._channels.get(topic)
        if channel is None:
            known = ", ".join(self._channels) or "none yet"
            raise McapLogError(
                f"topic {topic!r} is not registered (registered: {known}): call register_json_channel first"
            )
        if channel.message_encoding != "json":
            raise McapLogError(
                f"topic {topic} carries {channel.schema_name} messages ({channel.message_encoding}): "
                "write JSON on another topic"
            )
        try:
            data = encode_json(message)
        except TypeError as exc:
            raise McapLogError(f"message on {topic} cannot be written as JSON: {exc}") from exc
        self._add(topic, channel, data, seconds_to_ns(log_time_s))

    def write_metrics(self, topic: str, metrics: Mapping[str, Any], log_time_s: float) -> None:
        """Write one set of metrics, e.g. ``{"timesteps": 4096, "reward/centroid": 0.4}`` (see module doc).

        The first call on a topic registers it with a schema of the names it gives (``herdctl.metrics``);
        later calls may add names (the schema lists the first call's; decoding is unaffected).
        """
        nested = nest_metrics(metrics)
        channel = self._channels.get(topic)
        if channel is not None and channel.message_encoding != "json":
            raise McapLogError(
                f"topic {topic} carries {channel.schema_name} messages: write metrics on another topic"
            )
        if channel is None:
            self.register_json_channel(
                topic, json_schema_of(nested, title="herdctl.metrics"), "herdctl.metrics"
            )
        self.write(topic, nested, log_time_s)

    def write_scene(
        self,
        topic: str,
        log_time_s: float,
        drones: np.ndarray,
        cows: np.ndarray,
        *,
        drone_mask: np.ndarray | None = None,
        style: SceneStyle | None = None,
        metadata: Mapping[str, Any] | None = None,
    ) -> None:
        """Write one step of an episode as a ``foxglove.SceneUpdate``.

        :param topic: one per episode, e.g. ``/eval/episodes/17/scene``.
        :param log_time_s: the step's time in seconds (see the module doc for the convention).
        :param drones: ``(D, 2)`` drone positions in metres; ``drone_mask`` ``(D,)`` picks the flying slots.
        :param cows: ``(C, 2)`` cow positions in metres.
        :param style: sizes and colours (:class:`~herdctl.tracking.foxglove.SceneStyle`).
        :param metadata: key-values attached to the step's entities, e.g. ``{"episode": 17}``.
        """
        time_ns = seconds_to_ns(log_time_s)
        try:
            message = scene_update(time_ns, drones, cows, drone_mask, style or SceneStyle(), metadata)
        except ValueError as exc:
            raise McapLogError(f"scene on {topic}: {exc}") from exc
        self.write_foxglove(topic, message, log_time_s)

    def write_foxglove(self, topic: str, message: Any, log_time_s: float) -> None:
        """Write one foxglove-sdk message (any of :mod:`foxglove.messages`), protobuf-encoded; the first
        message on a topic registers it with the SDK's schema of the message's type."""
        name = f"foxglove.{type(message).__name__}"
        channel = self._channels.get(topic)
        if channel is None:
            self.register_foxglove_channel(topic, type(message))
            channel = self._channels[topic]
        elif channel.schema_name != name:
            raise McapLogError(
                f"topic {topic} is registered with schema {channel.schema_name}: cannot write {name} on it"
            )
        time_ns = seconds_to_ns(log_time_s)
        self._check_open()
        self._add(topic, channel, message.encode(), time_ns)

    def mirror_to(self, sink: MessageSink | None) -> None:
        """Send every message written from now on to ``sink`` too (``None``: stop)."""
        self._mirror = sink

    def elapsed_s(self) -> float:
        """Seconds since this writer opened (the clock for metrics' log times)."""
        return self._clock() - self._opened_at

    def _add(self, topic: str, channel: _Channel, data: bytes, time_ns: int) -> None:
        seq = self._sequence[channel.id]
        self._sequence[channel.id] = seq + 1
        self._writer.add_message(
            channel_id=channel.id, log_time=time_ns, data=data, publish_time=time_ns, sequence=seq
        )
        if self._mirror is not None:
            self._mirror.log(topic, channel.schema, channel.message_encoding, data, time_ns)
        self.messages_written += 1
        self._pending += len(data) + _MESSAGE_OVERHEAD
        if self._pending >= self._chunk_size or (
            self._flush_interval_s is not None and self._clock() - self._last_flush >= self._flush_interval_s
        ):
            self.flush()

    # -- ending --------------------------------------------------------------------------------------

    def flush(self) -> None:
        """Close the open chunk (if it holds messages) and hand everything written so far to the OS."""
        self._check_open()
        self._writer.flush()
        self._pending = 0
        self._last_flush = self._clock()

    def close(self) -> None:
        """Write the summary and close the file; the file is then complete. Calling it again does nothing."""
        if self._closed:
            return
        self._closed = True
        try:
            self._writer.finish()
            self._file.flush()
            os.fsync(self._file.fileno())
        finally:
            self._file.close()

    @property
    def closed(self) -> bool:
        """Whether :meth:`close` was called."""
        return self._closed

    def _check_open(self) -> None:
        if self._closed:
            raise McapLogError(f"the MCAP writer for {self.path} is closed: open a new one to write more")

    def __enter__(self) -> McapLogWriter:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        """Close the file whatever ended the block (an error, ``KeyboardInterrupt``); exceptions propagate."""
        self.close()
