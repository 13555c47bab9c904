"""herdctl render: frames chosen from the recording, the GIF written, and clear refusals."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest
from matplotlib import animation
from PIL import Image

from herdctl.report.errors import RenderError
from herdctl.report.logs import read_scene
from herdctl.report.render import frame_indices, pick_scene, render_episode


@pytest.fixture(scope="module")
def folder(tiny_evals: dict[str, Path], tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A copy of the session's learned evaluation (scenes of episodes 0 and 1 at 4 and 8 drones): renders
    are written into it."""
    return Path(shutil.copytree(tiny_evals["rl"], tmp_path_factory.mktemp("render") / "rl"))


def test_frames_are_resampled_to_the_video_rate() -> None:
    times = np.arange(61) * 0.1  # 6 s at 10 Hz
    assert frame_indices(times, fps=10).tolist() == list(range(61))
    fast = frame_indices(times, fps=10, speed=3.0)
    assert fast.tolist() == list(range(0, 61, 3))
    # the latest frame at or before each video frame (0, 0.1, ..., 0.5 s), then the last one
    uneven = frame_indices(np.array([0.0, 0.05, 0.5, 0.55]), fps=10)
    assert uneven.tolist() == [0, 1, 1, 1, 1, 2, 3]
    with pytest.raises(RenderError, match="allowed > 0"):
        frame_indices(times, fps=0)


def test_a_scene_is_picked_only_when_it_is_unambiguous() -> None:
    scenes = {("rl", 4, 0): "a", ("rl", 8, 0): "b", ("cbf", 8, 0): "c", ("rl", 8, 1): "d"}
    assert pick_scene(scenes, 1, None, None) == ("rl", 8, 1)
    assert pick_scene(scenes, 0, "cbf", None) == ("cbf", 8, 0)
    with pytest.raises(RenderError, match="recorded 2 times: choose one with --controller rl --drones 4"):
        pick_scene(scenes, 0, "rl", None)
    with pytest.raises(
        RenderError, match="no recorded scene for episode 7: scenes are recorded for cbf with 8"
    ):
        pick_scene(scenes, 7, None, None)


def test_an_episode_renders_to_a_gif_of_the_chosen_frames(folder: Path, tmp_path: Path) -> None:
    done = render_episode(folder, 1, drones=4, out=tmp_path / "ep.gif", speed=2.0)
    assert done.path == tmp_path / "ep.gif" and (done.controller, done.drone_count, done.episode) == (
        "rl",
        4,
        1,
    )
    frames, _ = read_scene(folder / "logs" / "eval.mcap", "/eval/scenes/rl/4/1")
    assert frames.times.size > 10  # the recorded scene, sampled at 10 Hz
    assert done.frames == frame_indices(frames.times, 10, 2.0).size
    with Image.open(done.path) as gif:
        assert gif.format == "GIF" and gif.n_frames == done.frames
        assert gif.info["duration"] == 100  # ms per frame at 10 fps


def test_the_default_output_goes_to_renders(folder: Path) -> None:
    done = render_episode(folder, 0, drones=8, speed=3.0)
    assert done.path == folder / "renders" / "rl-8drones-episode0.gif" and done.path.is_file()


def test_refusals_say_what_is_allowed(
    folder: Path, tiny_run, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    with pytest.raises(RenderError, match="allowed formats are .gif, .mp4"):
        render_episode(folder, 0, drones=8, out=tmp_path / "ep.avi")
    monkeypatch.setattr(animation.writers, "is_available", lambda name: False)
    with pytest.raises(RenderError, match="MP4 needs ffmpeg.*or write a .gif instead"):
        render_episode(folder, 0, drones=8, out=tmp_path / "ep.mp4")
    with pytest.raises(RenderError, match="recorded 2 times"):
        render_episode(folder, 0)
    with pytest.raises(RenderError, match="is a train folder: herdctl render reads evaluation folders"):
        render_episode(tiny_run.output_dir, 0)
