"""The live view: foxglove-sdk's WebSocket server serving an evaluation's scenes to a client on 127.0.0.1.

The client speaks Foxglove's WebSocket protocol (https://github.com/foxglove/ws-protocol) through the
``websockets`` package: it reads the server's ``advertise``, subscribes to every channel and decodes the
binary ``message data`` frames (opcode 1, subscription id, log time, payload) with the schema advertised.
"""

from __future__ import annotations

import asyncio
import base64
import json
import re
import socket
import struct
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import websockets
from mcap.records import Schema
from mcap_protobuf.decoder import DecoderFactory

from herdctl.errors import ConfigError
from herdctl.evaluate.command import evaluate
from herdctl.evaluate.plan import plan_evaluation
from herdctl.tracking import McapLogWriter
from herdctl.tracking.formats import LIVE_SCENE
from herdctl.tracking.foxglove import scene_schema
from herdctl.tracking.live import LiveView, LiveViewError
from herdctl.tracking.mcap_log import json_schema

SUBPROTOCOL = "foxglove.sdk.v1"
TINY = ["controller=cbf", "eval.drone_counts=[4]", "eval.episodes=1", "eval.episode_seconds=2"]


def _free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return int(sock.getsockname()[1])


async def _first_message(port: int, topic_prefix: str, timeout_s: float) -> dict[str, Any]:
    """Connect (retrying until the server is up), subscribe to every advertised channel, and return the first
    message on a topic starting with ``topic_prefix``: its topic, schema, log time and payload."""
    deadline = time.monotonic() + timeout_s
    while True:
        try:
            ws = await websockets.connect(
                f"ws://127.0.0.1:{port}", subprotocols=[SUBPROTOCOL], open_timeout=2, close_timeout=0.5
            )
            break
        except OSError:
            if time.monotonic() > deadline:
                raise
            await asyncio.sleep(0.05)
    channels: dict[int, dict[str, Any]] = {}
    async with ws:
        while True:
            left = deadline - time.monotonic()
            if left <= 0:
                raise TimeoutError(f"no message on {topic_prefix}* within {timeout_s} s")
            raw = await asyncio.wait_for(ws.recv(), left)
            if isinstance(raw, str):
                msg = json.loads(raw)
                if msg["op"] == "advertise":
                    fresh = [c for c in msg["channels"] if c["id"] not in channels]
                    channels.update({c["id"]: c for c in fresh})
                    subs = [{"id": c["id"], "channelId": c["id"]} for c in fresh]
                    await ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))
                refused = re.search(r"unknown channel: (\d+)", msg.get("message", ""))
                if msg["op"] == "status" and refused and int(refused[1]) in channels:
                    # A channel advertised while we were connected can be refused if subscribed at once
                    # (herdctl.tracking.live): as Foxglove's app would, ask again.
                    await asyncio.sleep(0.05)
                    sub = {"id": int(refused[1]), "channelId": int(refused[1])}
                    await ws.send(json.dumps({"op": "subscribe", "subscriptions": [sub]}))
                continue
            opcode, sub_id, log_time = struct.unpack_from("<BIQ", raw)
            channel = channels[sub_id]  # subscription ids are the channel ids (above)
            if opcode == 1 and channel["topic"].startswith(topic_prefix):
                return {"channel": channel, "log_time": log_time, "payload": raw[13:]}


def _decode(channel: dict[str, Any], payload: bytes) -> Any:
    data = base64.b64decode(channel["schema"])  # protobuf schemas are advertised base64-encoded
    schema = Schema(id=1, name=channel["schemaName"], encoding=channel["schemaEncoding"], data=data)
    decoder = DecoderFactory().decoder_for(channel["encoding"], schema)
    assert decoder is not None
    return decoder(payload)


def _client(port: int, prefix: str, result: dict[str, Any], timeout_s: float) -> None:
    try:
        result.update(asyncio.run(_first_message(port, prefix, timeout_s)))
    except BaseException as exc:  # reported by the test, not lost in the thread
        result["error"] = exc


def test_a_client_receives_the_scenes_the_writer_mirrors_on_one_merged_topic(tmp_path: Path) -> None:
    merge = {"/eval/scenes/": "/live/scene"}
    channels = [("/live/scene", scene_schema(), "protobuf")]  # before the server: clients can subscribe
    live_view = LiveView("127.0.0.1", 0, merge, channels=channels)
    with live_view as live, McapLogWriter(tmp_path / "l.mcap") as log:
        assert live.port > 0 and live.url == f"ws://127.0.0.1:{live.port}"
        log.mirror_to(live)
        result: dict[str, Any] = {}
        client = threading.Thread(target=_client, args=(live.port, "/live/", result, 10.0), daemon=True)
        client.start()
        assert live.wait_for_subscriber(10.0)
        for episode in (0, 1):  # two episodes' topics, served on one live topic
            for t in range(5):
                at = 100.0 * episode + 0.1 * t
                drones = np.array([[1.0 + episode, 2.0]])
                log.write_scene(
                    f"/eval/scenes/cbf/4/{episode}", at, drones, np.array([[3.0, 4.0], [5.0, 6.0]])
                )
        client.join(10.0)
    assert not client.is_alive() and "error" not in result, result.get("error")
    assert result["channel"]["topic"] == "/live/scene"
    assert result["channel"]["schemaName"] == "foxglove.SceneUpdate"
    assert result["log_time"] == 0  # the first step: nothing was lost while the client subscribed
    scene = _decode(result["channel"], result["payload"])
    by_id = {e.id: e for e in scene.entities}
    assert by_id["drones"].cubes[0].pose.position.x == 1.0
    assert [s.pose.position.y for s in by_id["cows"].spheres] == [4.0, 6.0]
    with pytest.raises(LiveViewError, match="live topic /live/scene serves foxglove.SceneUpdate messages"):
        live.advertise("/live/scene", json_schema({"title": "x"}), "json")


def test_herdctl_eval_live_serves_its_scenes(tmp_path: Path) -> None:
    port = _free_port()
    result: dict[str, Any] = {}
    client = threading.Thread(target=_client, args=(port, LIVE_SCENE, result, 30.0), daemon=True)
    client.start()
    args = [*TINY, "eval.trajectory_episodes=1", "eval.live=true", f"eval.live_port={port}"]
    evaluate([*args, "eval.live_wait_s=20", f"out={tmp_path / 'eval'}"])
    client.join(30.0)
    assert not client.is_alive() and "error" not in result, result.get("error")
    assert result["channel"]["topic"] == LIVE_SCENE
    scene = _decode(result["channel"], result["payload"])
    by_id = {e.id: e for e in scene.entities}
    assert len(by_id["drones"].cubes) == 4 and len(by_id["cows"].spheres) > 0
    meta = {kv.key: kv.value for kv in by_id["drones"].metadata}
    assert meta == {"controller": "cbf", "drones": "4", "episode": "0"}


def test_live_view_errors_name_the_problem(tmp_path: Path) -> None:
    with LiveView("127.0.0.1", 0) as taken:
        with pytest.raises(LiveViewError, match=rf"cannot serve on 127.0.0.1:{taken.port} .*choose another"):
            LiveView("127.0.0.1", taken.port)
        out = tmp_path / "eval"
        with pytest.raises(LiveViewError, match="cannot serve on"):  # before the folder is made
            evaluate([*TINY, "eval.live=true", f"eval.live_port={taken.port}", f"out={out}"])
        assert not out.exists()
    with pytest.raises(ConfigError, match=r"eval.live_port=70000 is out of range: allowed a TCP port"):
        plan_evaluation([*TINY, "eval.live_port=70000"])
    with pytest.raises(
        ConfigError, match=r"eval.live=true shows the recorded episodes.*trajectory_episodes=0"
    ):
        plan_evaluation([*TINY, "eval.live=true", "eval.trajectory_episodes=0"])
    with pytest.raises(ConfigError, match=r"eval.live_wait_s=-1.0 is out of range"):
        plan_evaluation([*TINY, "eval.live_wait_s=-1"])
