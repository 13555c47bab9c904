"""The live view: what an MCAP log receives, served to Foxglove over foxglove-sdk's WebSocket server.

:class:`LiveView` starts foxglove-sdk's server (https://docs.foxglove.dev/docs/sdk/websocket-server) in a
context of its own and takes messages as :meth:`herdctl.tracking.McapLogWriter.mirror_to` hands them over:
the same topics, schemas (Foxglove's protobuf ``SceneUpdate``, herdctl's JSON schemas) and log times as the
file. In Foxglove: *Open connection*, *Foxglove WebSocket*, ``ws://<host>:<port>``. The server sends a
message only to clients subscribed to its topic when it is logged; nothing is kept for clients that
connect later (the MCAP file has everything).
"""

from __future__ import annotations

import threading
import time
from types import TracebackType

import foxglove
from foxglove.websocket import ChannelView, Client

from herdctl.tracking.errors import TrackingError


class LiveViewError(TrackingError):
    """The live view's server could not start."""


class _Subscriptions:
    """foxglove-sdk's ``ServerListener``: sets an event once a client subscribes to any topic."""

    def __init__(self) -> None:
        self.subscribed = threading.Event()

    def on_subscribe(self, client: Client, channel: ChannelView) -> None:
        self.subscribed.set()


class LiveView:
    """A foxglove-sdk WebSocket server that serves the messages it is given (a :class:`MessageSink`).

    :param host: the address to bind to (``127.0.0.1``: this machine only; ``0.0.0.0``: every interface).
    :param port: the TCP port (Foxglove's default is 8765); 0 picks a free one (:attr:`port` says which).
    :param wait_s: before the first message on the first topic is sent, wait up to this many seconds for a
        client to subscribe (0: do not wait), so that a viewer opened beforehand misses nothing.
    :param name: the server's name, shown in Foxglove.
    :raises LiveViewError: the server cannot bind (the port is taken, the host is not an address here).
    """

    def __init__(self, host: str = "127.0.0.1", port: int = 8765, wait_s: float = 0.0, name: str = "herdctl"):
        self._context = foxglove.Context()
        self._listener = _Subscriptions()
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
        self.wait_s = float(wait_s)
        self._channels: dict[str, foxglove.Channel] = {}
        self._waited = False
        self._stopped = False

    @property
    def url(self) -> str:
        """The address to open in Foxglove."""
        return f"ws://{self.host}:{self.port}"

    def log(
        self, topic: str, schema: foxglove.Schema, message_encoding: str, data: bytes, log_time_ns: int
    ) -> None:
        """Serve one encoded message on ``topic`` (advertised with ``schema`` on its first message)."""
        if self._stopped:
            return
        channel = self._channels.get(topic)
        if channel is None:
            channel = foxglove.Channel(
                topic, schema=schema, message_encoding=message_encoding, context=self._context
            )
            self._channels[topic] = channel
            if not self._waited:
                self._waited = True
                self.wait_for_subscriber(self.wait_s)
        channel.log(data, log_time=int(log_time_ns))

    def wait_for_subscriber(self, timeout_s: float) -> bool:
        """Wait up to ``timeout_s`` seconds until a client subscribes to a topic; whether one did."""
        deadline = time.monotonic() + max(0.0, timeout_s)
        while not self._listener.subscribed.is_set():
            left = deadline - time.monotonic()
            if left <= 0:
                return False
            self._listener.subscribed.wait(min(left, 0.05))
        return True

    def stop(self) -> None:
        """Close the channels and stop the server; calling it again does nothing."""
        if self._stopped:
            return
        self._stopped = True
        for channel in self._channels.values():
            channel.close()
        self._server.stop()

    def __enter__(self) -> LiveView:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.stop()
