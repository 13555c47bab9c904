"""MCAP logs, read back (the writer: :mod:`herdctl.tracking.mcap_log`).

:class:`McapLogReader` iterates a topic's messages decoded: JSON channels as Python values, protobuf
channels (Foxglove's schemas) as protobuf messages through ``mcap_protobuf``'s decoder. A complete file is
read through its index (chunks of other topics are skipped); a file whose writer died is read linearly up
to its last whole chunk, and the reader reports it incomplete instead of failing.
"""

from __future__ import annotations

import functools
import json
import os
import struct
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path
from typing import IO, Any, NamedTuple

import zstandard
from mcap.exceptions import McapError
from mcap.reader import NonSeekingReader, SeekingReader
from mcap.records import Channel, Message, Schema

from herdctl.tracking.errors import McapLogError

MCAP_MAGIC = b"\x89MCAP0\r\n"
# What a cut or damaged file raises inside the mcap reader (short reads surface as struct or zstd errors).
_READ_ERRORS = (
    McapError,
    struct.error,
    zstandard.ZstdError,
    ValueError,
    KeyError,
    IndexError,
    EOFError,
    RuntimeError,
)


@functools.lru_cache(maxsize=1)
def _protobuf_decoders() -> Any:
    """mcap_protobuf's decoder factory, imported on first use (half a second that metrics-only readers,
    and every command that imports tracking, need not pay)."""
    from mcap_protobuf.decoder import DecoderFactory

    return DecoderFactory()


class LoggedMessage(NamedTuple):
    """One decoded message.

    :param topic: its topic.
    :param log_time_ns: its log time in nanoseconds.
    :param data: the decoded JSON, or the protobuf message of a Foxglove schema (``foxglove.SceneUpdate``).
    :param schema_name: e.g. ``herdctl.metrics`` or ``foxglove.SceneUpdate``.
    """

    topic: str
    log_time_ns: int
    data: Any
    schema_name: str

    @property
    def log_time_s(self) -> float:
        """The log time in seconds."""
        return self.log_time_ns / 1e9


class McapLogReader:
    """Reads the JSON messages of an MCAP log, complete or cut short.

    After an iteration has run to its end, :attr:`complete` says whether the file was whole (``None``
    before) and :attr:`problem` describes what stopped it otherwise. Each iteration reads the file anew.

    :param path: the MCAP file.
    :param validate_crcs: check chunk checksums (slower); a mismatch then stops reading like a cut file.
    :raises McapLogError: the file is missing or is not an MCAP file.
    """

    def __init__(self, path: str | Path, *, validate_crcs: bool = False) -> None:
        self.path = Path(path)
        self.validate_crcs = validate_crcs
        self.complete: bool | None = None
        self.problem: str | None = None
        if not self.path.is_file():
            raise McapLogError(f"no MCAP log at {self.path}: the file does not exist")
        with open(self.path, "rb") as fh:
            head = fh.read(len(MCAP_MAGIC))
        if not (head == MCAP_MAGIC or (len(head) < len(MCAP_MAGIC) and MCAP_MAGIC.startswith(head))):
            raise McapLogError(
                f"{self.path} is not an MCAP file: it starts with {head!r}, "
                f"not MCAP's magic bytes {MCAP_MAGIC!r}"
            )

    def iter_messages(self, topics: str | Iterable[str] | None = None) -> Iterator[LoggedMessage]:
        """The messages of ``topics`` (one, several, or all when ``None``) in file order, JSON decoded."""
        wanted = [topics] if isinstance(topics, str) else (None if topics is None else list(topics))
        decoders: dict[int, Callable[[bytes], Any]] = {}
        for schema, channel, message in self._iter_raw(wanted):
            if channel.message_encoding == "protobuf" and schema is not None:
                decode = decoders.get(schema.id)
                if decode is None:
                    found = _protobuf_decoders().decoder_for("protobuf", schema)
                    if found is None:
                        raise McapLogError(f"{self.path}: topic {channel.topic} has no protobuf schema")
                    decode = decoders[schema.id] = found
                try:
                    data = decode(message.data)
                except Exception as exc:  # protobuf raises its own DecodeError
                    raise McapLogError(
                        f"{self.path}: message on {channel.topic} at {message.log_time} ns "
                        f"is not a valid {schema.name} ({exc})"
                    ) from exc
                yield LoggedMessage(channel.topic, message.log_time, data, schema.name)
                continue
            if channel.message_encoding != "json":
                raise McapLogError(
                    f"{self.path}: topic {channel.topic} is encoded as {channel.message_encoding!r}: "
                    "herdctl reads json and protobuf channels only"
                )
            try:
                data = json.loads(message.data)
            except ValueError as exc:
                raise McapLogError(
                    f"{self.path}: message on {channel.topic} at {message.log_time} ns "
                    f"is not valid JSON ({exc})"
                ) from exc
            yield LoggedMessage(channel.topic, message.log_time, data, schema.name if schema else "")

    def read(self, topics: str | Iterable[str] | None = None) -> list[LoggedMessage]:
        """:meth:`iter_messages` as a list; :attr:`complete` is set afterwards."""
        return list(self.iter_messages(topics))

    def topic_counts(self) -> dict[str, int]:
        """Messages per topic in the file (all that can be read); sets :attr:`complete`."""
        counts: dict[str, int] = {}
        for _, channel, _ in self._iter_raw(None):
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
        return counts

    def metadata(self) -> dict[str, dict[str, str]]:
        """The file's metadata records by name (``herdctl``: the writer's ``metadata``), as far as readable.

        The writer puts them right after the header, so a cut file keeps them.
        """
        found: dict[str, dict[str, str]] = {}
        with open(self.path, "rb") as fh:
            try:
                for record in NonSeekingReader(fh).iter_metadata():
                    found[record.name] = dict(record.metadata)
            except _READ_ERRORS:
                pass
        return found

    def _iter_raw(self, topics: list[str] | None) -> Iterator[tuple[Schema | None, Channel, Message]]:
        self.complete = None
        self.problem = None
        with open(self.path, "rb") as fh:
            size = os.fstat(fh.fileno()).st_size
            if size < 2 * len(MCAP_MAGIC):
                self._stop(
                    f"{self.path} is incomplete: {size} bytes, no MCAP records (the writer died at once)"
                )
                return
            fh.seek(-len(MCAP_MAGIC), os.SEEK_END)
            whole = fh.read(len(MCAP_MAGIC)) == MCAP_MAGIC
            fh.seek(0)
            count = 0
            try:
                if whole and self._has_index(fh):
                    fh.seek(0)
                    source = SeekingReader(fh, validate_crcs=self.validate_crcs)
                else:
                    fh.seek(0)
                    source = NonSeekingReader(fh, validate_crcs=self.validate_crcs)
                for record in source.iter_messages(topics=topics, log_time_order=False):
                    count += 1
                    yield record
            except _READ_ERRORS as exc:
                where = fh.tell()
                cause = "it ends inside a record" if where >= size else f"a record is damaged ({exc!r})"
                self._stop(
                    f"{self.path} is incomplete: {cause} near byte {where} of {size}; "
                    f"{count} messages before that were read (was the writing process killed?)"
                )
                return
        self.complete = True

    def _has_index(self, fh: IO[bytes]) -> bool:
        try:
            summary = SeekingReader(fh).get_summary()
        except _READ_ERRORS:
            return False
        return summary is not None and len(summary.chunk_indexes) > 0

    def _stop(self, problem: str) -> None:
        self.complete = False
        self.problem = problem


def read_topic(path: str | Path, topic: str) -> tuple[list[LoggedMessage], bool]:
    """The messages of one topic and whether the file was complete."""
    reader = McapLogReader(path)
    messages = reader.read(topic)
    return messages, bool(reader.complete)
