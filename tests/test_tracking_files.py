"""The file helpers under tracking/: atomic writes, the formats' names and topics, the checkpoint checks
shared by training and the learned controller."""

from __future__ import annotations

import os
from pathlib import Path
from types import SimpleNamespace

import pytest

from herdctl.evaluate.config import CONTROLLERS
from herdctl.tracking import atomic, formats, palette
from herdctl.tracking.checkpoint import CheckpointError, check_layout, layout_record, remove_partial_writes


def test_an_atomic_write_replaces_the_file_whole(tmp_path: Path) -> None:
    path = tmp_path / "sub" / "summary.json"
    atomic.write_atomic(path, "old")
    inode = path.stat().st_ino
    atomic.write_atomic(path, b"new")
    assert path.read_text() == "new" and path.stat().st_ino != inode  # renamed into place, not rewritten
    assert sorted(p.name for p in path.parent.iterdir()) == ["summary.json"]


def test_a_failed_atomic_write_leaves_the_old_file_and_no_partial(tmp_path: Path) -> None:
    path = tmp_path / "episodes.csv"
    atomic.write_atomic(path, "header\nrow\n")
    with pytest.raises(RuntimeError, match="disk full"), atomic.atomic_file(path, newline="") as fh:
        fh.write("header\nhalf a ro")
        raise RuntimeError("disk full")
    assert path.read_text() == "header\nrow\n"
    assert [p.name for p in tmp_path.iterdir()] == ["episodes.csv"]


def test_atomic_file_refuses_modes_that_would_not_replace(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="allowed 'w' or 'wb'"), atomic.atomic_file(tmp_path / "x", "a"):
        pass
    assert not (tmp_path / "x").exists()


def test_partial_checkpoint_writes_of_old_and_new_names_are_removed(tmp_path: Path) -> None:
    old = tmp_path / ".final.zip.partial"  # the name of revisions before tracking/atomic.py
    new = atomic.partial_path(tmp_path / "final.zip")
    kept = tmp_path / "final.zip"
    for path in (old, new, kept):
        path.write_bytes(b"x")
    assert new.name == f".final.zip.{os.getpid()}.partial"
    assert sorted(p.name for p in remove_partial_writes(tmp_path)) == sorted([old.name, new.name])
    assert [p.name for p in tmp_path.iterdir()] == ["final.zip"]


def _slices(*blocks: tuple[str, int]) -> list[SimpleNamespace]:
    out, offset = [], 0
    for name, length in blocks:
        out.append(SimpleNamespace(name=name, offset=offset, length=length))
        offset += length
    return out


def test_the_layout_check_names_the_first_difference() -> None:
    trained = _slices(("own", 10), ("neighbour_xy", 8), ("cattle_xy", 32))
    state = {"observation_layout": layout_record(trained)}
    check_layout("c.zip", state, _slices(("own", 10), ("neighbour_xy", 8), ("cattle_xy", 32)), "fix it")
    other = _slices(("own", 10), ("neighbour_xy", 16), ("cattle_xy", 32))
    with pytest.raises(CheckpointError) as err:
        check_layout("c.zip", state, other, "use its env and obs groups")
    message = str(err.value)
    assert "('neighbour_xy', 10, 8) vs ('neighbour_xy', 10, 16)" in message
    assert "checkpoint 50 values, this config 58" in message and message.endswith(
        "use its env and obs groups"
    )
    with pytest.raises(CheckpointError, match="0 slices vs 3"):
        check_layout("c.zip", {}, trained, "retrain")  # a checkpoint without a layout matches none


@pytest.mark.parametrize("attempt", [1, 2, 13])
def test_train_log_names_round_trip(attempt: int) -> None:
    assert formats.parse_train_log_name(formats.train_log_name(attempt)) == attempt
    assert formats.train_log_name(1) == "train.mcap"


def test_scene_topics_round_trip_and_others_are_not_scenes() -> None:
    assert formats.parse_train_scene_topic(formats.train_scene_topic(7)) == 7
    topic = formats.eval_scene_topic("rl/best", 8, 1_000_003)  # a controller name with a slash survives
    assert formats.parse_eval_scene_topic(topic) == ("rl/best", 8, 1_000_003)
    for other in (formats.TRAIN_METRICS, formats.EVAL_EPISODES, "/eval/scenes/cbf/8", "/eval/scenes/cbf/x/1"):
        assert formats.parse_eval_scene_topic(other) is None
        assert formats.parse_train_scene_topic(other) is None
    assert (
        formats.parse_train_log_name("train-x.mcap") is None
        and formats.parse_train_log_name("eval.mcap") is None
    )


def test_evaluation_episodes_get_disjoint_time_segments_and_step_topics_are_not_scenes() -> None:
    length = 80.0
    starts = [formats.episode_start_s(k, length) for k in range(5)]
    assert starts == [k * (length + formats.EPISODE_GAP_S) for k in range(5)]
    assert all(b - a > length for a, b in zip(starts, starts[1:], strict=False))  # a gap between episodes
    step = formats.eval_step_topic("cbf", 8, 3)
    assert step == "/eval/steps/cbf/8/3" and formats.parse_eval_scene_topic(step) is None


def test_the_palette_gives_every_controller_a_colour_and_rgba_in_foxglove_terms() -> None:
    named = {name: palette.controller_colour(name) for name in CONTROLLERS}
    assert len(set(named.values())) == len(CONTROLLERS)  # one colour each, told apart in a figure
    assert palette.COW_COLOUR not in named.values()
    assert palette.controller_colour("rl/best") == named["rl"]
    assert palette.controller_colour("someone-new") in palette.EXTRA_COLOURS
    assert palette.rgba("#ff8000", 0.5) == (1.0, 128 / 255, 0.0, 0.5)
    with pytest.raises(ValueError, match="colour 'red' is not allowed: expected '#rrggbb'"):
        palette.rgba("red")


def test_the_episode_table_columns_are_unique_and_apart_from_the_shield_columns() -> None:
    columns = [*formats.EPISODE_COLUMNS, *formats.SHIELD_COLUMNS]
    assert len(set(columns)) == len(columns)
    assert formats.EPISODE_COLUMNS[:3] == ("controller", "drone_count", "episode")
