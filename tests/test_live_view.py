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
from herdctl.tracking.formats import EVAL_EPISODES, LIVE_SCENE, LIVE_STEPS
from herdctl.tracking.foxglove import scene_schema
from herdctl.tracking.live import LiveView, LiveViewError
from herdctl.tracking.mcap_log import json_schema

SUBPROTOCOL = "foxglove.sdk.v1"
TINY = ["controller=cbf", "eval.drone_counts=[4]", "eval.episodes=1", "eval.episode_seconds=2"]


def _free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return int(sock.getsockname()[1])


async def _connect(port: int, timeout_s: float) -> Any:
    """A WebSocket client of the live view on 127.0.0.1, retrying until the server is up (or timeout_s)."""
    deadline = time.monotonic() + timeout_s
    while True:
        try:
            return await websockets.connect(
                f"ws://127.0.0.1:{port}", subprotocols=[SUBPROTOCOL], open_timeout=2, close_timeout=0.5
            )
        except OSError:
            if time.monotonic() > deadline:
                raise
            await asyncio.sleep(0.05)


async def _answer(ws: Any, msg: dict[str, Any], channels: dict[int, dict[str, Any]]) -> None:
    """A client's answer to one of the server's text messages: subscribe to every channel it advertises
    (subscription ids are the channel ids), and ask again for one it refused as unknown."""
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


async def _first_message(port: int, topic_prefix: str, timeout_s: float) -> dict[str, Any]:
    """Connect (retrying until the server is up), subscribe to every advertised channel, and return the first
    message on a topic starting with ``topic_prefix``: its topic, schema, log time and payload."""
    deadline = time.monotonic() + timeout_s
    ws = await _connect(port, timeout_s)
    channels: dict[int, dict[str, Any]] = {}
    async with ws:
        while True:
            left = deadline - time.monotonic()
            if left <= 0:
                raise TimeoutError(f"no message on {topic_prefix}* within {timeout_s} s")
            raw = await asyncio.wait_for(ws.recv(), left)
            if isinstance(raw, str):
                await _answer(ws, json.loads(raw), channels)
                continue
            opcode, sub_id, log_time = struct.unpack_from("<BIQ", raw)
            channel = channels[sub_id]  # subscription ids are the channel ids (_answer)
            if opcode == 1 and channel["topic"].startswith(topic_prefix):
                return {"channel": channel, "log_time": log_time, "payload": raw[13:]}


async def _every_message(port: int, inbox: _Inbox, timeout_s: float) -> None:
    """Connect (retrying until the server is up), subscribe to every advertised channel, and put each
    message in ``inbox`` as it arrives, until the server closes the connection."""
    deadline = time.monotonic() + timeout_s
    ws = await _connect(port, timeout_s)
    channels: dict[int, dict[str, Any]] = {}
    async with ws:
        try:
            while True:
                raw = await asyncio.wait_for(ws.recv(), max(0.0, deadline - time.monotonic()))
                if isinstance(raw, str):
                    await _answer(ws, json.loads(raw), channels)
                    continue
                opcode, sub_id, log_time = struct.unpack_from("<BIQ", raw)
                if opcode == 1:
                    inbox.put({"channel": channels[sub_id], "log_time": log_time, "payload": raw[13:]})
        except websockets.ConnectionClosed:
            return


class _Inbox:
    """The messages a client thread has received, in order, and a condition to wait on them."""

    def __init__(self) -> None:
        self.changed = threading.Condition()
        self.messages: list[dict[str, Any]] = []
        self.error: BaseException | None = None

    def put(self, message: dict[str, Any]) -> None:
        with self.changed:
            self.messages.append(message)
            self.changed.notify_all()

    def on(self, topic: str) -> list[dict[str, Any]]:
        with self.changed:
            return [m for m in self.messages if m["channel"]["topic"] == topic]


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


def test_herdctl_eval_live_streams_an_episodes_scenes_while_its_batch_plays(
    tmp_path: Path, monkeypatch
) -> None:
    """Halfway through the batch (the evaluation's only one), the evaluation waits until the client holds
    three scenes: streamed per step they are there; sent at the batch's end, as before, they could not be,
    and the wait would end empty. The wait is on the client's inbox, not a sleep."""
    from herdctl.evaluate.display import EvalProgress
    from herdctl.protocol.play import BatchProgress

    port = _free_port()
    inbox = _Inbox()

    def listen() -> None:
        try:
            asyncio.run(_every_message(port, inbox, 120.0))
        except BaseException as exc:  # reported by the test, not lost in the thread
            inbox.error = exc

    client = threading.Thread(target=listen, daemon=True)
    client.start()
    halfway: dict[str, Any] = {}
    step = EvalProgress.step

    def wait_halfway(self: EvalProgress, progress: BatchProgress) -> None:
        step(self, progress)
        if progress.step == progress.horizon // 2:
            with inbox.changed:
                inbox.changed.wait_for(lambda: len(inbox.on(LIVE_SCENE)) >= 3, timeout=20.0)
            halfway.update(step=progress.step, scenes=inbox.on(LIVE_SCENE), steps=inbox.on(LIVE_STEPS))
            halfway["episodes"] = inbox.on(EVAL_EPISODES)

    monkeypatch.setattr(EvalProgress, "step", wait_halfway)
    args = [
        *TINY,
        "eval.trajectory_episodes=1",
        "eval.live=true",
        f"eval.live_port={port}",
        "eval.live_hz=10",
    ]
    evaluate([*args, "eval.live_wait_s=20", f"out={tmp_path / 'eval'}"])
    client.join(30.0)
    assert not client.is_alive() and inbox.error is None, inbox.error
    scenes = halfway["scenes"]  # eval.episode_seconds=2 at 60 Hz: 120 steps
    assert halfway["step"] == 60 and len(scenes) >= 3 and not halfway["episodes"]  # the batch plays on
    times = [m["log_time"] for m in scenes]
    assert times == sorted(times) and len(set(times)) == len(times)  # in time order, one per step sent
    assert times[:3] == pytest.approx([0, 100_000_000, 200_000_000], abs=2)  # every 6th step: 0.1 s
    assert times[-1] <= 1_000_000_002  # all from steps already played (60 of 120: 1 s)
    decoded = [_decode(m["channel"], m["payload"]) for m in scenes]
    for scene in decoded:
        by_id = {e.id: e for e in scene.entities}
        meta = {kv.key: kv.value for kv in by_id["drones"].metadata}
        assert (
            meta == {"controller": "cbf", "drones": "4", "episode": "0"} and len(by_id["drones"].cubes) == 4
        )
    first, third = ({e.id: e for e in s.entities}["drones"].cubes for s in (decoded[0], decoded[2]))
    assert [c.pose.position.x for c in first] != [c.pose.position.x for c in third]  # the drones moved
    assert halfway["steps"] and json.loads(halfway["steps"][0]["payload"])["effectiveness"] is not None
    # After the batch: the rest of the episode's scenes, then its /eval/episodes message, each step once.
    every = inbox.on(LIVE_SCENE)
    assert [m["log_time"] for m in every[: len(scenes)]] == times
    assert len(every) == 21 and [m["log_time"] for m in every] == sorted(m["log_time"] for m in every)
    (episode,) = inbox.on(EVAL_EPISODES)
    assert json.loads(episode["payload"])["episode"] == 0


def test_a_batch_observer_sees_every_step_as_the_batch_records_it() -> None:
    """What the live stream is built on: run_batch shows its observer the start and every step, in order,
    the positions and series it records for that step, and which episodes still play."""
    from herdctl.control import CBFConfig, CBFController
    from herdctl.protocol.play import BatchStep, run_batch

    plan = plan_evaluation([*TINY, "eval.episode_seconds=1"])
    cbf = CBFConfig.from_mapping(plan.config.get("controller", {}))
    seen: list[tuple[int, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]] = []

    def observe(step: BatchStep) -> None:  # copies: the arrays are the world's own
        values = step.values["effectiveness"].copy()
        seen.append(
            (
                step.step,
                step.drone_xy.copy(),
                step.drone_mask.copy(),
                step.cattle_xy.copy(),
                values,
                step.alive.copy(),
            )
        )

    ids = np.array([0, 1])
    batch = run_batch(
        lambda core: CBFController(cbf), plan.env, 4, ids, 1000, record_trajectories=True, observe=observe
    )
    last = int(batch.steps.max())
    assert [s[0] for s in seen] == list(range(last + 1))
    for t, drones, mask, cows, effectiveness, alive in seen:
        frame = batch.trajectories[t]
        for j in np.flatnonzero(alive | (batch.steps == t)):  # playing, or ending at this step
            assert mask[j].sum() == 4
            assert np.array_equal(drones[j][mask[j]], frame[j, : batch.n_slots][mask[j]])
            assert np.array_equal(cows[j], frame[j, batch.n_slots :])
            assert effectiveness[j] == batch.series["effectiveness"][t, j]
        assert list(alive) == [bool(t < n) for n in batch.steps]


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
    with pytest.raises(ConfigError, match=r"eval.live_hz=0.0 is out of range: allowed > 0 Hz"):
        plan_evaluation([*TINY, "eval.live_hz=0"])
