"""The live view: what an MCAP log receives, served to Foxglove over foxglove-sdk's WebSocket server.

:class:`LiveView` starts foxglove-sdk's server (https://docs.foxglove.dev/docs/sdk/websocket-server) in a
context of its own and takes messages as :meth:`herdctl.tracking.McapLogWriter.mirror_to` hands them over:
the same schemas (Foxglove's protobuf ``SceneUpdate``, herdctl's JSON schemas) and log times as the file. In
Foxglove: *Open connection*, *Foxglove WebSocket*, ``ws://<host>:<port>``.

Topics. The server sends a message only to the clients subscribed to its channel at that moment, and a
client can subscribe to a channel only after it is advertised; a channel made for a new topic mid-run would
lose its first messages. So the live topics are advertised once, up front (``channels``, before the server
starts), and ``merge`` can map topic prefixes to one of them each (every episode's scene topic to one live
scene topic: each step's entities replace the last). Other topics are served under their own names from
their first message. Nothing is kept for clients that connect later: the MCAP file has everything.
``herdctl eval`` streams the episode in play on its live topics itself (:class:`herdctl.evaluate.log.
LiveStream`, asking :meth:`LiveView.subscribed` first) and mirrors the rest of its log here.

Channels made before the server starts reach a client in the advertisement it gets on connecting. A channel
made while a client is connected is advertised to it at once, and a client that subscribes to it at once
can be refused ("unknown channel"): the CI saw this once with foxglove-sdk 0.30.3. So the channels known up
front are made up front.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Mapping, Sequence
from types import TracebackType

import foxglove
from foxglove.websocket import ChannelView, Client, ServerListener

from herdctl.tracking.errors import TrackingError

SUBSCRIBE_SETTLE_S = (
    0.1  # s a subscription is given to take effect before :meth:`wait_for_subscriber` returns
)


class LiveViewError(TrackingError):
    """The live view's server could not start, or a topic was given two schemas."""


class _Subscriptions(ServerListener):
    """foxglove-sdk's ``ServerListener``: records the topics clients have subscribed to (its other callbacks
    are the protocol's no-ops)."""

    def __init__(self) -> None:
        self.changed = threading.Condition()
        self.topics: set[str] = set()

    def on_subscribe(self, client: Client, channel: ChannelView) -> None:
        with self.changed:
            self.topics.add(channel.topic)
            self.changed.notify_all()


class LiveView:
    """A foxglove-sdk WebSocket server that serves the messages it is given (a ``MessageSink`` of
    :mod:`herdctl.tracking.mcap_log`).

    :param host: the address to bind to (``127.0.0.1``: this machine only; ``0.0.0.0``: every interface).
    :param port: the TCP port (Foxglove's default is 8765); 0 picks a free one (:attr:`port` says which).
    :param merge: topic prefix -> the live topic that serves every topic starting with it (see the module
        docstring), e.g. ``{"/eval/scenes/": "/eval/live/scene"}``.
    :param name: the server's name, shown in Foxglove.
    :param channels: ``(topic, schema, message encoding)`` of the channels to advertise before the server
        starts (see the module docstring); :meth:`advertise` adds more later.
    :raises LiveViewError: the server cannot bind (the port is taken, the host is not an address here).
    """

    def __init__(
        self,
        host: str = "127.0.0.1",
        port: int = 8765,
        merge: Mapping[str, str] | None = None,
        name: str = "herdctl",
        channels: Sequence[tuple[str, foxglove.Schema, str]] = (),
    ) -> None:
        self._context = foxglove.Context()
        self._listener = _Subscriptions()
        self._merge = dict(merge or {})
        self._channels: dict[str, tuple[foxglove.Channel, str]] = {}
        self._stopped = False
        for topic, schema, encoding in channels:
            self.advertise(topic, schema, encoding)
        try:
            self._server = foxglove.start_server(
                name=name, host=host, port=port, context=self._context, server_listener=self._listener
            )
        except Exception as exc:  # foxglove-sdk raises its own error types from Rust
            raise LiveViewError(
                f"the live view cannot serve on {host}:{port} ({exc}): choose another host or port "
                "(0: any free port)"
            ) from exc
        self.host = host
        self.port = int(self._server.port)

    @property
    def url(self) -> str:
        """The address to open in Foxglove."""
        return f"ws://{self.host}:{self.port}"

    def live_topic(self, topic: str) -> str:
        """The topic that serves ``topic``: its ``merge`` target, else itself."""
        for prefix, target in self._merge.items():
            if topic.startswith(prefix):
                return target
        return topic

    def advertise(self, topic: str, schema: foxglove.Schema, message_encoding: str) -> None:
        """Advertise ``topic``'s channel now, so clients can subscribe before its first message."""
        existing = self._channels.get(topic)
        if existing is not None:
            if existing[1] != schema.name:
                raise LiveViewError(
                    f"live topic {topic} serves {existing[1]} messages: cannot serve {schema.name} on it"
                )
            return
        channel = foxglove.Channel(
            topic, schema=schema, message_encoding=message_encoding, context=self._context
        )
        self._channels[topic] = (channel, schema.name)

    def log(
        self, topic: str, schema: foxglove.Schema, message_encoding: str, data: bytes, log_time_ns: int
    ) -> None:
        """Serve one encoded message of ``topic`` (on :meth:`live_topic`) at its log time."""
        if self._stopped:
            return
        target = self.live_topic(topic)
        self.advertise(target, schema, message_encoding)
        self._channels[target][0].log(data, log_time=int(log_time_ns))

    def subscribed(self, topic: str) -> bool:
        """Whether a client is subscribed to ``topic`` now, so that a message logged on it reaches one (a
        sender can skip encoding what nobody watches).

        :param topic: a live topic (:meth:`live_topic`).
        :return: True while its channel has a subscriber.
        """
        entry = self._channels.get(topic)
        return entry is not None and not self._stopped and bool(entry[0].has_sinks())

    def wait_for_subscriber(self, timeout_s: float, topic: str | None = None) -> bool:
        """Wait up to ``timeout_s`` seconds until a client subscribes to ``topic`` (None: to any topic);
        whether one did. A client subscribes channel by channel as they are advertised, so a wait for any
        topic can end before the one whose first messages matter (the scenes) is subscribed."""

        def done() -> bool:
            return bool(self._listener.topics) if topic is None else topic in self._listener.topics

        with self._listener.changed:
            subscribed = self._listener.changed.wait_for(done, timeout=max(0.0, timeout_s))
        if subscribed:
            # foxglove-sdk calls on_subscribe before it registers the client as the channel's sink
            # (foxglove/foxglove-sdk PR 533): a message logged at once could miss the client.
            time.sleep(SUBSCRIBE_SETTLE_S)
        return subscribed

    def stop(self) -> None:
        """Close the channels and stop the server; calling it again does nothing."""
        if self._stopped:
            return
        self._stopped = True
        for channel, _ in self._channels.values():
            channel.close()
        self._server.stop()

    def __enter__(self) -> LiveView:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.stop()
