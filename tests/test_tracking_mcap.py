"""MCAP logs: metrics and scene round trips, Foxglove schemas, truncated files, flush policy, errors."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory as ProtobufDecoderFactory

from herdctl.tracking import (
    McapLogError,
    McapLogReader,
    McapLogWriter,
    SceneStyle,
    flatten_metrics,
    nest_metrics,
    read_topic,
    scene_positions,
)
from herdctl.tracking.mcap_log import json_schema_of
from herdctl.tracking.metric_names import sanitize_metric_name
from herdctl.tracking.palette import controller_colour, rgba


def test_metrics_round_trip_nested_with_schema(tmp_path: Path) -> None:
    path = tmp_path / "train.mcap"
    sets = [
        {
            "timesteps": 4096 * (i + 1),
            "reward/centroid": 0.1 * i,
            "reward/spacing": np.float32(0.25),
            "level": i,
        }
        for i in range(3)
    ]
    sets[1]["loss/value"] = float("nan")  # written as null: JSON has no NaN
    with McapLogWriter(path, metadata={"run_id": "abc123", "seed": 3}) as log:
        for i, metrics in enumerate(sets):
            log.write_metrics("/train/metrics", metrics, 2.5 * i)
        log.write_metrics("/eval/metrics", {"effectiveness": 0.7}, 1.0)

    reader = McapLogReader(path)
    got = reader.read("/train/metrics")
    assert reader.complete is True and reader.problem is None
    assert [m.log_time_ns for m in got] == [0, 2_500_000_000, 5_000_000_000]
    assert got[2].data == {"timesteps": 12288, "reward": {"centroid": 0.2, "spacing": 0.25}, "level": 2}
    assert got[1].data["loss"] == {"value": None}
    assert flatten_metrics(got[0].data) == {
        "timesteps": 4096,
        "reward/centroid": 0.0,
        "reward/spacing": 0.25,
        "level": 0,
    }
    assert {m.schema_name for m in got} == {"herdctl.metrics"}
    assert reader.topic_counts() == {"/train/metrics": 3, "/eval/metrics": 1}
    assert read_topic(path, "/eval/metrics")[0][0].data == {"effectiveness": 0.7}
    assert reader.metadata() == {"herdctl": {"run_id": "abc123", "seed": "3"}}

    with open(path, "rb") as fh:  # the schema and encodings as Foxglove sees them
        summary = make_reader(fh).get_summary()
    channel = next(c for c in summary.channels.values() if c.topic == "/train/metrics")
    schema = summary.schemas[channel.schema_id]
    assert (channel.message_encoding, schema.encoding) == ("json", "jsonschema")
    props = json.loads(schema.data)["properties"]
    assert props["reward"] == {
        "type": "object",
        "properties": {"centroid": {"type": "number"}, "spacing": {"type": "number"}},
    }


def test_nesting_of_metric_names() -> None:
    flat = {"a": 1, "b/c": 2.0, "b/d/e": True, "arr": [1.0, 2.0]}
    assert nest_metrics(flat) == {"a": 1, "b": {"c": 2.0, "d": {"e": True}}, "arr": [1.0, 2.0]}
    assert flatten_metrics(nest_metrics(flat)) == flat
    assert json_schema_of({"x": [1.5], "s": "t", "f": False})["properties"] == {
        "x": {"type": "array", "items": {"type": "number"}},
        "s": {"type": "string"},
        "f": {"type": "boolean"},
    }
    with pytest.raises(McapLogError, match="metric 'a/b' clashes with metric 'a'"):
        nest_metrics({"a": 1, "a/b": 2})
    with pytest.raises(McapLogError, match="metric 'a' clashes"):
        nest_metrics({"a/b": 2, "a": 1})
    for bad in ("reward centroid", "reward//x", "1st", "a-b", ""):
        with pytest.raises(McapLogError, match="is not allowed: use '/'-separated parts"):
            nest_metrics({bad: 1})
    assert sanitize_metric_name("eval/success rate@8") == "eval/success_rate_8"
    assert sanitize_metric_name("eval//8drones") == "eval/_8drones"


def _foxglove_messages(path: Path) -> list[tuple[Any, Any, Any, Any]]:
    """(schema, channel, message, decoded) of every message, read with mcap's own reader and Foxglove's
    protobuf decoder (mcap_protobuf), not herdctl's."""
    with open(path, "rb") as fh:
        reader = make_reader(fh, decoder_factories=[ProtobufDecoderFactory()])
        return list(reader.iter_decoded_messages())


def test_scene_round_trip_as_foxglove_scene_updates(tmp_path: Path) -> None:
    rng = np.random.default_rng(1)
    steps, dt = 30, 0.1
    drones = rng.uniform(-10, 10, (steps, 8, 2))
    cows = rng.uniform(-10, 10, (steps, 16, 2))
    mask = np.array([True] * 6 + [False] * 2)  # two padded drone slots
    path = tmp_path / "eval.mcap"
    style = SceneStyle.for_controller("cbf")
    with McapLogWriter(path) as log:
        for t in range(steps):
            log.write_scene(
                "/eval/episodes/3/scene",
                100.0 + t * dt,
                drones[t],
                cows[t],
                drone_mask=mask,
                style=style,
                metadata={"episode": 3},
            )

    decoded = _foxglove_messages(path)
    assert len(decoded) == steps
    for t, (schema, channel, message, scene) in enumerate(decoded):
        # Foxglove's terms: its protobuf schema, by the name its panels recognise.
        assert (schema.name, schema.encoding, channel.message_encoding) == (
            "foxglove.SceneUpdate",
            "protobuf",
            "protobuf",
        )
        assert scene.DESCRIPTOR.full_name == "foxglove.SceneUpdate"
        assert message.log_time == round((100.0 + t * dt) * 1e9)
        by_id = {entity.id: entity for entity in scene.entities}
        assert set(by_id) == {"drones", "cows"}
        cubes, spheres = by_id["drones"].cubes, by_id["cows"].spheres
        got_drones = np.array([(c.pose.position.x, c.pose.position.y) for c in cubes])
        got_cows = np.array([(s.pose.position.x, s.pose.position.y) for s in spheres])
        np.testing.assert_array_equal(got_drones, drones[t][mask])  # doubles: written exactly
        np.testing.assert_array_equal(got_cows, cows[t])
        assert {c.pose.position.z for c in cubes} == {SceneStyle().drone_z}
        assert {s.pose.position.z for s in spheres} == {SceneStyle().cow_z}
        colour = cubes[0].color
        assert (colour.r, colour.g, colour.b, colour.a) == pytest.approx(rgba(controller_colour("cbf")))
        for entity in scene.entities:
            stamp = entity.timestamp
            assert stamp.seconds * 10**9 + stamp.nanos == message.log_time
            assert entity.frame_id == "world"
            assert [(kv.key, kv.value) for kv in entity.metadata] == [("episode", "3")]
    # herdctl's reader gives the same positions through scene_positions.
    got = McapLogReader(path).read("/eval/episodes/3/scene")
    assert {m.schema_name for m in got} == {"foxglove.SceneUpdate"}
    positions = scene_positions(got[4].data)
    np.testing.assert_array_equal(positions.drones, drones[4][mask])
    np.testing.assert_array_equal(positions.cows, cows[4])


def test_scene_with_altitudes_and_no_drones_decodes(tmp_path: Path) -> None:
    path = tmp_path / "s.mcap"
    with McapLogWriter(path) as log:
        log.write_scene(
            "/a", 1.5, np.array([[1.0, 2.0, 3.0]]), np.array([[3.0, 4.0]]), style=SceneStyle(frame_id="map")
        )
        log.write_scene("/b", 2.0, np.zeros((0, 2)), np.array([[-5.5, 6.25]]), metadata={"k": 'q"uote'})
    (_, _, _, a), (_, _, _, b) = _foxglove_messages(path)
    assert a.entities[0].cubes[0].pose.position.z == 3.0 and a.entities[0].frame_id == "map"
    assert a.entities[0].timestamp.seconds == 1 and a.entities[0].timestamp.nanos == 500_000_000
    assert len(b.entities[0].cubes) == 0 and b.entities[1].spheres[0].pose.position.y == 6.25
    assert b.entities[1].metadata[0].value == 'q"uote'


def test_scene_positions_of_logs_written_as_json() -> None:
    """Evaluation folders written before foxglove-sdk hold JSON scenes: the report still reads them."""

    def prim(x: float, y: float) -> dict[str, Any]:
        return {"pose": {"position": {"x": x, "y": y, "z": 0.4}}}

    old = {
        "deletions": [],
        "entities": [
            {"id": "drones", "cubes": [prim(1.0, 2.0), prim(3.0, 4.0)]},
            {"id": "cows", "spheres": [prim(-1.0, 0.5)]},
        ],
    }
    positions = scene_positions(old)
    np.testing.assert_array_equal(positions.drones, [[1.0, 2.0], [3.0, 4.0]])
    np.testing.assert_array_equal(positions.cows, [[-1.0, 0.5]])
    with pytest.raises(McapLogError, match="not a herdctl scene message: no cows entity"):
        scene_positions({"entities": [{"id": "drones", "cubes": []}]})


def test_channels_of_one_schema_share_one_schema_record(tmp_path: Path) -> None:
    path = tmp_path / "e.mcap"
    with McapLogWriter(path) as log:
        for episode in range(4):
            log.write_scene(f"/eval/scenes/cbf/4/{episode}", 0.0, np.zeros((2, 2)), np.ones((3, 2)))
            log.write_metrics(f"/eval/steps/{episode}", {"effectiveness": 50.0}, 0.0)
    with open(path, "rb") as fh:
        summary = make_reader(fh).get_summary()
    assert len(summary.channels) == 8
    names = sorted(schema.name for schema in summary.schemas.values())
    assert names == ["foxglove.SceneUpdate", "herdctl.metrics"]


class _Recorder:
    def __init__(self) -> None:
        self.got: list[tuple[str, str, str, bytes, int]] = []

    def log(self, topic: str, schema: Any, message_encoding: str, data: bytes, log_time_ns: int) -> None:
        self.got.append((topic, schema.name, message_encoding, data, log_time_ns))


def test_a_mirror_receives_what_the_file_receives_from_then_on(tmp_path: Path) -> None:
    path = tmp_path / "m.mcap"
    mirror = _Recorder()
    with McapLogWriter(path) as log:
        log.write_metrics("/before", {"a": 1}, 0.0)
        log.mirror_to(mirror)
        log.write_metrics("/m", {"a": 2}, 1.0)
        log.write_scene("/s", 2.0, np.zeros((1, 2)), np.ones((1, 2)))
        log.mirror_to(None)
        log.write_metrics("/m", {"a": 3}, 3.0)
    assert [(t, n, e, ns) for t, n, e, _, ns in mirror.got] == [
        ("/m", "herdctl.metrics", "json", 1_000_000_000),
        ("/s", "foxglove.SceneUpdate", "protobuf", 2_000_000_000),
    ]
    raw = {m.channel.topic: m.message.data for m in _raw_messages(path) if m.message.log_time in (1e9, 2e9)}
    assert mirror.got[0][3] == raw["/m"] and mirror.got[1][3] == raw["/s"]


class _Raw(NamedTuple):
    channel: Any
    message: Any


def _raw_messages(path: Path) -> list[_Raw]:
    with open(path, "rb") as fh:
        return [_Raw(c, m) for _, c, m in make_reader(fh).iter_messages()]


def _write_metric_stream(path: Path, n: int, chunk_size: int) -> list[dict[str, Any]]:
    sets = [{"i": i, "loss/policy": math.sin(i), "loss/value": math.cos(i)} for i in range(n)]
    with McapLogWriter(path, chunk_size=chunk_size, flush_interval_s=None, metadata={"run": "r1"}) as log:
        for i, metrics in enumerate(sets):
            log.write_metrics("/train/metrics", metrics, 0.01 * i)
    return [nest_metrics(m) for m in sets]


def test_a_truncated_file_yields_all_but_its_last_chunk(tmp_path: Path) -> None:
    whole = tmp_path / "whole.mcap"
    written = _write_metric_stream(whole, 400, chunk_size=2048)
    with open(whole, "rb") as fh:
        chunks = sorted(make_reader(fh).get_summary().chunk_indexes, key=lambda c: c.chunk_start_offset)
    assert len(chunks) > 5
    last = chunks[-1]
    data = whole.read_bytes()

    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: last.chunk_start_offset + last.chunk_length // 2])  # killed while writing it
    reader = McapLogReader(cut)
    got = reader.read("/train/metrics")
    before_last = [m for i, m in enumerate(written) if round(0.01 * i * 1e9) < last.message_start_time]
    assert [m.data for m in got] == before_last and 0 < len(got) < len(written)
    assert reader.complete is False
    assert "cut.mcap is incomplete: it ends inside a record" in reader.problem
    assert reader.metadata() == {"herdctl": {"run": "r1"}}  # written first, so it survives the cut
    assert f"{len(got)} messages before that were read" in reader.problem

    cut.write_bytes(data[: len(data) - 20])  # every chunk whole, the summary cut: all messages, incomplete
    reader = McapLogReader(cut)
    assert [m.data for m in reader.read()] == written and reader.complete is False
    whole_reader = McapLogReader(whole)  # the indexed path gives the same messages
    assert [m.data for m in whole_reader.read()] == written and whole_reader.complete is True


@pytest.mark.parametrize("size", [0, 5, 8])
def test_a_file_cut_before_any_record_is_empty_and_incomplete(tmp_path: Path, size: int) -> None:
    whole = tmp_path / "whole.mcap"
    _write_metric_stream(whole, 10, chunk_size=2048)
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(whole.read_bytes()[:size])
    reader = McapLogReader(cut)
    assert reader.read() == [] and reader.complete is False and "incomplete" in reader.problem


def test_a_file_that_is_not_mcap_is_a_clear_error(tmp_path: Path) -> None:
    path = tmp_path / "notes.mcap"
    path.write_text("step,reward\n1,0.5\n")
    with pytest.raises(McapLogError, match=r"notes\.mcap is not an MCAP file: it starts with b'step,rew'"):
        McapLogReader(path)
    with pytest.raises(McapLogError, match=r"no MCAP log at .*missing\.mcap: the file does not exist"):
        McapLogReader(tmp_path / "missing.mcap")


def test_chunks_reach_the_disk_by_time_and_by_size(tmp_path: Path) -> None:
    now = [0.0]
    path = tmp_path / "live.mcap"
    log = McapLogWriter(path, chunk_size=10_000, flush_interval_s=2.0, clock=lambda: now[0])
    log.write_metrics("/train/metrics", {"i": 0}, 0.0)
    reader = McapLogReader(path)
    assert reader.read() == [] and reader.complete is False  # still in the open chunk
    now[0] = 2.5
    log.write_metrics("/train/metrics", {"i": 1}, 1.0)  # the interval has passed: the chunk goes out
    assert [m.data["i"] for m in reader.read()] == [0, 1] and reader.complete is False
    for i in range(2, 200):  # ~20 bytes each: 10 kB fills before the next interval
        log.write_metrics("/train/metrics", {"i": i, "pad": "x" * 30}, float(i))
    flushed = [m.data["i"] for m in reader.read()]
    assert 2 < len(flushed) < 200 and flushed == list(range(len(flushed)))
    log.close()
    log.close()  # twice is harmless
    assert [m.data["i"] for m in reader.read()] == list(range(200)) and reader.complete is True
    with pytest.raises(McapLogError, match="is closed: open a new one"):
        log.write_metrics("/train/metrics", {"i": 0}, 0.0)


def test_keyboard_interrupt_inside_the_block_still_closes_the_file(tmp_path: Path) -> None:
    path = tmp_path / "train.mcap"
    with pytest.raises(KeyboardInterrupt):
        with McapLogWriter(path) as log:
            log.write_metrics("/train/metrics", {"i": 1}, 0.0)
            raise KeyboardInterrupt
    reader = McapLogReader(path)
    assert [m.data for m in reader.read()] == [{"i": 1}] and reader.complete is True


def test_writer_errors_name_the_problem(tmp_path: Path) -> None:
    (tmp_path / "exists.mcap").write_bytes(b"")
    with pytest.raises(
        McapLogError, match=r"exists\.mcap exists: choose another file name, or pass overwrite=True"
    ):
        McapLogWriter(tmp_path / "exists.mcap")
    with pytest.raises(McapLogError, match=r"compression='gzip' is unknown: allowed zstd, lz4, none"):
        McapLogWriter(tmp_path / "a.mcap", compression="gzip")
    with pytest.raises(McapLogError, match=r"chunk_size=0 is out of range"):
        McapLogWriter(tmp_path / "b.mcap", chunk_size=0)
    with McapLogWriter(tmp_path / "c.mcap") as log:
        with pytest.raises(McapLogError, match=r"topic '/x' is not registered \(registered: none yet\)"):
            log.write("/x", {"a": 1}, 0.0)
        with pytest.raises(McapLogError, match=r"topic 'train' is not allowed: start with '/'"):
            log.write_metrics("train", {"a": 1}, 0.0)
        with pytest.raises(McapLogError, match=r"log time -1.0 s is not allowed"):
            log.write_metrics("/train/metrics", {"a": 1}, -1.0)
        with pytest.raises(McapLogError, match=r"message on /train/metrics cannot be written as JSON"):
            log.write("/train/metrics", {"a": object()}, 0.0)
        with pytest.raises(
            McapLogError,
            match=r"registered with schema herdctl.metrics: cannot write foxglove.SceneUpdate on it",
        ):
            log.write_scene("/train/metrics", 0.0, np.zeros((1, 2)), np.zeros((1, 2)))
        with pytest.raises(McapLogError, match=r"drone_mask must have shape \(2,\)"):
            log.write_scene("/s", 0.0, np.zeros((2, 2)), np.zeros((1, 2)), drone_mask=np.ones(3, bool))
        log.write_scene("/s", 0.0, np.zeros((2, 2)), np.zeros((1, 2)))
        with pytest.raises(
            McapLogError, match=r"topic /s carries foxglove.SceneUpdate messages \(protobuf\)"
        ):
            log.write("/s", {"a": 1}, 0.0)
        with pytest.raises(McapLogError, match=r"topic /s carries foxglove.SceneUpdate messages"):
            log.write_metrics("/s", {"a": 1}, 0.0)
    McapLogWriter(tmp_path / "exists.mcap", overwrite=True).close()
    assert McapLogReader(tmp_path / "exists.mcap").read() == []


def test_the_header_reaches_the_disk_as_the_writer_opens(tmp_path: Path) -> None:
    """A process killed right after opening its log leaves a readable file, never a 0-byte one."""
    path = tmp_path / "train.mcap"
    log = McapLogWriter(path, metadata={"run_id": "abc"})
    try:
        assert path.stat().st_size > 0
        assert McapLogReader(path).metadata() == {"herdctl": {"run_id": "abc"}}
    finally:
        log.close()
