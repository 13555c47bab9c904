"""herdctl eval: the protocol's folder, per-episode table, summary and MCAP; pairing; bad input."""

from __future__ import annotations

import csv
import json
import shutil
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from mcap.decoder import DecoderFactory as McapDecoderFactory
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory

from herdctl.errors import ConfigError, HerdctlError
from herdctl.evaluate.command import evaluate
from herdctl.evaluate.plan import plan_evaluation
from herdctl.protocol.episodes import convergence_step
from herdctl.tracking import McapLogReader, RunFolder, RunFolderError
from herdctl.tracking.checkpoint import CheckpointError
from herdctl.tracking.formats import (
    EPISODE_COLUMNS,
    EPISODE_GAP_S,
    EVAL_EPISODES,
    HERD_COLUMNS,
    SHIELD_COLUMNS,
    STEP_FIELDS,
    SUMMARY_JSON,
    SUMMARY_KEYS,
    episode_start_s,
    eval_scene_topic,
    eval_step_topic,
)
from herdctl.tracking.palette import controller_colour, rgba

SMALL = ["eval.drone_counts=[4,8]", "eval.episodes=3", "eval.episode_seconds=8", "eval.trajectory_episodes=1"]


def rows_of(folder: Path) -> list[dict[str, str]]:
    with open(folder / "episodes.csv") as fh:
        return list(csv.DictReader(fh))


@pytest.fixture(scope="module")
def cbf_eval(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("cbf") / "eval"
    return evaluate(["controller=cbf", *SMALL, f"out={out}"])


def test_eval_folder_holds_table_summary_and_log(cbf_eval: Path) -> None:
    rows = rows_of(cbf_eval)
    assert list(rows[0]) == [*EPISODE_COLUMNS, *SHIELD_COLUMNS, *HERD_COLUMNS]
    assert len(rows) == 6
    # Every drone count plays the same scenarios.
    by_count = {c: sorted(int(r["episode"]) for r in rows if r["drone_count"] == c) for c in ("4", "8")}
    assert by_count["4"] == by_count["8"] == [0, 1, 2]
    document = json.loads((cbf_eval / SUMMARY_JSON).read_text())
    assert tuple(document) == SUMMARY_KEYS  # the writer keeps to the schema its readers are given
    summary = document["rows"]
    for row in summary:
        finals = [
            float(r["final_effectiveness"]) for r in rows if int(r["drone_count"]) == row["drone_count"]
        ]
        assert row["effectiveness_mean"] == pytest.approx(np.mean(finals))
        assert row["effectiveness_median"] == pytest.approx(np.median(finals))
    manifest = RunFolder.open(cbf_eval).manifest
    assert manifest.kind == "eval" and manifest.status.value == "completed"
    assert manifest.extra["controller"] == "cbf" and manifest.extra["drone_counts"] == [4, 8]
    reader = McapLogReader(cbf_eval / "logs" / "eval.mcap")
    episodes = [m.data for m in reader.iter_messages("/eval/episodes")]
    assert reader.complete and len(episodes) == 6
    e = episodes[0]
    assert set(e["series"]) >= {"effectiveness", "centroid_distance", "drone_range", "evenness"}
    assert len(e["series"]["effectiveness"]) == e["steps"] // 6 + 1  # 10 Hz of 60 Hz
    scenes = [t for t in reader.topic_counts() if t.startswith("/eval/scenes/cbf/")]
    assert sorted(scenes) == ["/eval/scenes/cbf/4/0", "/eval/scenes/cbf/8/0"]


class _JsonDecoders(McapDecoderFactory):
    """mcap's reader ships no JSON decoder: json channels decode with json.loads."""

    def decoder_for(self, message_encoding: str, schema: Any) -> Callable[[bytes], Any] | None:
        return json.loads if message_encoding == "json" else None


def test_eval_log_has_one_time_base_and_plottable_steps_in_foxglove_terms(cbf_eval: Path) -> None:
    """Read with mcap's reader and Foxglove's protobuf decoder, not herdctl's: each episode on its own time
    segment (k x (8 s + EPISODE_GAP_S)), scenes as foxglove.SceneUpdate, steps as plain numbers."""
    with open(cbf_eval / "logs" / "eval.mcap", "rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory(), _JsonDecoders()])
        decoded = list(reader.iter_decoded_messages())
    by_topic: dict[str, list[tuple[float, Any, str]]] = {}
    for schema, channel, message, value in decoded:
        by_topic.setdefault(channel.topic, []).append((message.log_time / 1e9, value, schema.name))
    segment = 8.0 + EPISODE_GAP_S
    starts = [t for t, _, _ in by_topic[EVAL_EPISODES]]
    assert starts == pytest.approx([k * segment for k in range(6)])  # 4 drones: 0..2, 8 drones: 3..5
    assert starts == pytest.approx([episode_start_s(k, 8.0) for k in range(6)])
    episodes = {(e["drone_count"], e["episode"]): e for _, e, _ in by_topic[EVAL_EPISODES]}
    for drones, k in ((4, 0), (8, 3)):  # episode 0 of each drone count is recorded
        scene = by_topic[eval_scene_topic("cbf", drones, 0)]
        steps = by_topic[eval_step_topic("cbf", drones, 0)]
        assert {name for _, _, name in scene} == {"foxglove.SceneUpdate"}
        assert {name for _, _, name in steps} == {"herdctl.eval.Step"}
        times = [t for t, _, _ in scene]
        assert times[0] == pytest.approx(k * segment) and times[-1] <= k * segment + 8.0 + 1e-9
        assert [t for t, _, _ in steps] == times
        first = scene[0][1]
        assert first.DESCRIPTOR.full_name == "foxglove.SceneUpdate"
        drones_entity = next(e for e in first.entities if e.id == "drones")
        assert len(drones_entity.cubes) == drones
        colour = drones_entity.cubes[0].color
        assert (colour.r, colour.g, colour.b) == pytest.approx(rgba(controller_colour("cbf"))[:3])
        rows = [value for _, value, _ in steps]
        assert set(rows[0]) == set(STEP_FIELDS)
        assert all(isinstance(v, float | int) for row in rows for v in row.values() if v is not None)
        series = episodes[(drones, 0)]["series"]
        for name in STEP_FIELDS:  # the same samples as the episode's series
            assert [row[name] for row in rows] == series[name]


def test_cbf_is_safe_and_a_random_herder_is_worse(cbf_eval: Path, tmp_path: Path) -> None:
    rows = rows_of(cbf_eval)
    assert all(r["collided"] == "False" and int(r["unsafe_drone_steps"]) == 0 for r in rows)
    random = rows_of(evaluate(["controller=random", *SMALL, f"out={tmp_path / 'random'}"]))
    pairs = {(r["drone_count"], r["episode"]): float(r["final_effectiveness"]) for r in random}
    cbf_mean = np.mean([float(r["peak_effectiveness"]) for r in rows])
    random_mean = np.mean([float(r["peak_effectiveness"]) for r in random])
    assert len(pairs) == len(rows)
    assert cbf_mean > random_mean


def test_learned_policy_eval_goes_into_its_run(tiny_run, tmp_path: Path) -> None:
    run_dir = shutil.copytree(tiny_run.output_dir, tmp_path / "run")  # the shared run is read-only
    folder = evaluate([f"run={run_dir}", *SMALL])
    assert folder.parent.parent == run_dir / "evals"
    assert len(rows_of(folder)) == 6
    assert RunFolder.open(folder).manifest.extra["evaluates"] == str(run_dir)
    # A second evaluation gets its own folder.
    again = evaluate([f"run={run_dir}", *SMALL])
    assert again != folder and (folder / "episodes.csv").is_file()


def test_a_checkpoint_for_another_observation_layout_is_refused(tiny_run) -> None:
    with pytest.raises(CheckpointError, match="another observation layout"):
        evaluate([f"run={tiny_run.output_dir}", *SMALL, "obs.nearby_cattle=8"])


def test_bad_eval_input_is_named(tmp_path: Path, tiny_run) -> None:
    with pytest.raises(ConfigError, match="controller=rl needs run="):
        plan_evaluation(SMALL)
    with pytest.raises(RunFolderError, match="does not exist"):
        plan_evaluation(["run=" + str(tmp_path / "missing")])
    with pytest.raises(ConfigError, match=r"eval.episodes=0 is out of range"):
        plan_evaluation(["controller=cbf", "eval.episodes=0"])
    with pytest.raises(ConfigError, match=r"eval.drone_counts"):
        plan_evaluation(["controller=cbf", "eval.drone_counts=[2]"])
    broken = tmp_path / "broken.zip"
    broken.write_bytes(b"PK\x03\x04 not really")
    with pytest.raises(CheckpointError, match="damaged"):
        plan_evaluation([f"run={broken}"])


def test_nothing_is_overwritten_without_force(cbf_eval: Path) -> None:
    before = (cbf_eval / "episodes.csv").read_text()
    with pytest.raises(HerdctlError, match="pass --force"):
        evaluate(["controller=cbf", *SMALL, f"out={cbf_eval}"])
    assert (cbf_eval / "episodes.csv").read_text() == before
    replaced = evaluate(["controller=cbf", *SMALL, "eval.episodes=2", f"out={cbf_eval}"], force=True)
    assert len(rows_of(replaced)) == 4


def test_convergence_step_definition() -> None:
    series = np.array([10.0, 8.0, 5.0, 2.2, 1.9, 2.1, 2.0])
    assert convergence_step(series) == 3  # within 0.5 m (5 % of 10 m) of the final 2.0 from step 3 on
    assert convergence_step(np.array([3.0, 3.0])) == 0


def test_a_policy_trained_on_the_kinematic_backend_evaluates_on_pybullet(tiny_run, tmp_path: Path) -> None:
    folder = evaluate(
        [
            f"run={tiny_run.output_dir}",
            "env.backend=pybullet",
            "eval.drone_counts=[4]",
            "eval.episodes=2",
            "eval.episode_seconds=3",
            f"out={tmp_path / 'pybullet'}",
        ]
    )
    rows = rows_of(folder)
    assert len(rows) == 2 and all(int(r["steps"]) > 0 for r in rows)
    assert RunFolder.open(folder).load_config().env.backend == "pybullet"
