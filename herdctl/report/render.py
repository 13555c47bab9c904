"""``herdctl render``: one evaluated episode as an animated GIF (or MP4 where ffmpeg is installed).

The episode's positions come from its scene topic ``/eval/scenes/<controller>/<drone_count>/<episode>`` in
the evaluation folder's ``logs/eval.mcap`` (recorded for the first few episodes of each controller and drone
count). Each frame shows the drones (squares in their controller's colour,
:func:`herdctl.tracking.palette.controller_colour`) joined in angular order, the polygon whose winding
number scores the episode, and the cows (brown; filled when inside), with the time and the effectiveness
computed from the frame by :func:`herdctl.metrics.effectiveness`.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import NamedTuple

import numpy as np
from matplotlib import animation
from matplotlib.artist import Artist
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.colors import to_rgba
from matplotlib.figure import Figure
from PIL import Image

from herdctl import metrics
from herdctl.report.errors import RenderError
from herdctl.report.eval_folder import SceneKey, load_eval_source
from herdctl.report.inputs import folder_kind
from herdctl.report.logs import SceneFrames, read_scene
from herdctl.tracking.palette import COW_COLOUR, controller_colour

FORMATS = (".gif", ".mp4")
DEFAULT_FPS = 10.0
MAX_FRAMES = 1500  # 2.5 minutes at 10 fps (about 300 MB of frames): beyond that, raise the speed
DPI = 80


class Rendered(NamedTuple):
    """A written animation.

    :param path: the file.
    :param frames: frames in it.
    :param controller: the episode's controller.
    :param drone_count: its drones.
    :param episode: its scenario id.
    """

    path: Path
    frames: int
    controller: str
    drone_count: int
    episode: int


def frame_indices(times: np.ndarray, fps: float, speed: float = 1.0) -> np.ndarray:
    """Indices of the recorded frames to show, one per video frame: the recording resampled to ``fps``
    video frames per second, ``speed`` simulated seconds per video second (the latest frame at or before
    each video frame's time). The first and last recorded frames are always shown.

    :raises RenderError: ``fps`` or ``speed`` not > 0.
    """
    if not fps > 0 or not speed > 0:
        raise RenderError(f"fps={fps!r} and speed={speed!r} are out of range: allowed > 0")
    if times.size == 0:
        return np.zeros(0, dtype=int)
    targets = np.arange(0.0, times[-1] + 1e-9, speed / fps)
    idx = np.searchsorted(times, targets + 1e-9, side="right") - 1
    idx = np.clip(idx, 0, times.size - 1)
    if idx[-1] != times.size - 1:
        idx = np.append(idx, times.size - 1)
    return idx


def pick_scene(
    scenes: dict[SceneKey, str], episode: int, controller: str | None, drones: int | None
) -> SceneKey:
    """The one recorded scene matching the episode and the optional controller and drone count.

    :raises RenderError: none matches, or several do (the message lists what to choose from).
    """
    recorded = sorted(scenes)
    matches = [
        k
        for k in recorded
        if k[2] == episode
        and (controller is None or k[0] == controller)
        and (drones is None or k[1] == drones)
    ]
    if len(matches) == 1:
        return matches[0]
    if not matches:
        listing = "; ".join(f"{c} with {d} drones, episode {e}" for c, d, e in recorded[:12])
        more = f" (and {len(recorded) - 12} more)" if len(recorded) > 12 else ""
        asked = (
            f"episode {episode}"
            + (f" of {controller}" if controller else "")
            + (f" with {drones} drones" if drones is not None else "")
        )
        raise RenderError(
            f"no recorded scene for {asked}: scenes are recorded for {listing or 'no episode'}{more}"
        )
    options = ", ".join(f"--controller {c} --drones {d}" for c, d, _ in matches)
    raise RenderError(f"episode {episode} was recorded {len(matches)} times: choose one with {options}")


def _check_mp4() -> None:
    if not animation.writers.is_available("ffmpeg"):
        raise RenderError(
            "writing MP4 needs ffmpeg, which is not installed (e.g. apt-get install ffmpeg): "
            "install it, or write a .gif instead"
        )


def default_render_path(folder: Path, key: SceneKey) -> Path:
    """``<eval folder>/renders/<controller>-<drones>drones-episode<episode>.gif``."""
    controller, drones, episode = key
    return folder / "renders" / f"{controller}-{drones}drones-episode{episode}.gif"


class _Scene(NamedTuple):
    """The figure of an animation and a function that draws frame ``k`` into it."""

    fig: Figure
    dynamic: tuple[Artist, ...]
    update: Callable[[int], None]


def _scene(frames: SceneFrames, indices: np.ndarray, title: str, blit: bool, drone_colour: str) -> _Scene:
    """The figure with its static parts, and the artists that change from frame to frame (``animated``
    when blitting, so that a full draw leaves them out); the drones in ``drone_colour``."""
    drones, cows = frames.drones[indices], frames.cows[indices]
    inside = metrics.enclosed(drones, cows)  # (F, C)
    score = 100.0 * inside.mean(-1) if cows.shape[1] else np.zeros(len(indices))
    order = metrics.angular_order(drones)  # (F, D)
    polygon = np.take_along_axis(drones, order[..., None], axis=1)
    pts = np.concatenate([drones.reshape(-1, 2), cows.reshape(-1, 2)])
    lo, hi = pts.min(0) - 1.5, pts.max(0) + 1.5
    fig = Figure(figsize=(5.5, 5.5), dpi=DPI)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(title, fontsize=9)
    (ring,) = ax.plot([], [], color=drone_colour, ls="--", lw=0.8, animated=blit)
    drone_dots = ax.scatter([], [], s=40, marker="s", color=drone_colour, label="drones", animated=blit)
    cow_dots = ax.scatter([], [], s=24, color=COW_COLOUR, label="cattle", animated=blit)
    clock = ax.text(0.02, 0.97, "", transform=ax.transAxes, va="top", fontsize=9, animated=blit)
    # under the axes, so that it covers no cow
    fig.legend(handles=[drone_dots, cow_dots], loc="lower right", ncols=2, fontsize=8, frameon=False)
    fig.subplots_adjust(bottom=0.15)
    filled, hollow = np.array(to_rgba(COW_COLOUR)), np.zeros(4)

    def update(k: int) -> None:
        closed = np.concatenate([polygon[k], polygon[k][:1]]) if drones.shape[1] >= 3 else polygon[k]
        ring.set_data(closed[:, 0], closed[:, 1])
        drone_dots.set_offsets(drones[k])
        cow_dots.set_offsets(cows[k])
        cow_dots.set_facecolors(np.where(inside[k][:, None], filled, hollow))
        clock.set_text(f"t = {frames.times[indices[k]]:5.1f} s   effectiveness {score[k]:5.1f} %")

    return _Scene(fig, (ring, drone_dots, cow_dots, clock), update)


def _write_gif(scene: _Scene, count: int, path: Path, fps: float) -> None:
    """Blit each frame over the static background and write the GIF with Pillow, all frames on the first
    frame's palette."""
    canvas = scene.fig.canvas
    canvas.draw()
    background = canvas.copy_from_bbox(scene.fig.bbox)  # type: ignore[attr-defined]
    images: list[Image.Image] = []
    for k in range(count):
        canvas.restore_region(background)  # type: ignore[attr-defined]
        scene.update(k)
        for artist in scene.dynamic:
            scene.fig.draw_artist(artist)
        rgb = Image.fromarray(np.asarray(canvas.buffer_rgba())[..., :3])  # type: ignore[attr-defined]
        if images:
            images.append(rgb.quantize(palette=images[0], dither=Image.Dither.NONE))
        else:
            images.append(rgb.quantize(colors=128, method=Image.Quantize.MEDIANCUT))
    images[0].save(path, save_all=True, append_images=images[1:], duration=1000.0 / fps, loop=0)


def _write_mp4(scene: _Scene, count: int, path: Path, fps: float) -> None:
    """Each frame drawn whole and piped to ffmpeg by matplotlib's writer."""
    writer = animation.FFMpegWriter(fps=fps)
    with writer.saving(scene.fig, str(path), DPI):
        for k in range(count):
            scene.update(k)
            writer.grab_frame()


def write_animation(
    frames: SceneFrames, indices: np.ndarray, path: Path, title: str, fps: float, controller: str = "rl"
) -> None:
    """Draw the frames ``indices`` of ``frames`` into the animation file ``path`` (.gif, or .mp4 with
    ffmpeg), the drones in ``controller``'s colour."""
    mp4 = path.suffix.lower() == ".mp4"
    if mp4:
        _check_mp4()
    path.parent.mkdir(parents=True, exist_ok=True)
    scene = _scene(frames, indices, title, blit=not mp4, drone_colour=controller_colour(controller))
    (_write_mp4 if mp4 else _write_gif)(scene, len(indices), path, fps)


def render_episode(
    folder: str | Path,
    episode: int,
    *,
    controller: str | None = None,
    drones: int | None = None,
    out: str | Path | None = None,
    fps: float = DEFAULT_FPS,
    speed: float = 1.0,
) -> Rendered:
    """Render one evaluated episode of ``folder`` to ``out`` (default :func:`default_render_path`).

    :param folder: an evaluation folder.
    :param episode: the scenario id.
    :param controller: needed when the folder recorded the episode for several controllers.
    :param drones: needed when it recorded the episode for several drone counts.
    :param out: a ``.gif`` or ``.mp4`` path.
    :param fps: video frames per second.
    :param speed: simulated seconds per video second.
    :raises ReportInputError: the folder is not a readable evaluation folder.
    :raises RenderError: no such recorded episode, an unknown format, or MP4 without ffmpeg.
    """
    folder = Path(folder)
    kind = folder_kind(folder)
    if kind != "eval":
        raise RenderError(f"{folder} is a {kind} folder: herdctl render reads evaluation folders")
    path = Path(out) if out is not None else None
    if path is not None and path.suffix.lower() not in FORMATS:
        raise RenderError(f"cannot write {path}: allowed formats are {', '.join(FORMATS)}")
    if path is not None and path.suffix.lower() == ".mp4":
        _check_mp4()  # fail before reading anything
    source = load_eval_source(folder)
    key = pick_scene(source.scenes, episode, controller, drones)
    frames, _ = read_scene(source.log_path, source.scenes[key])
    indices = frame_indices(frames.times, fps, speed)
    if indices.size > MAX_FRAMES:
        raise RenderError(
            f"episode {episode} would take {indices.size} frames at fps={fps} and speed={speed}: "
            f"allowed at most {MAX_FRAMES}; raise --speed or lower --fps"
        )
    path = path or default_render_path(folder, key)
    title = f"{key[0]}, {key[1]} drones, episode {key[2]}"
    write_animation(frames, indices, path, title, fps, controller=key[0])
    return Rendered(path, int(indices.size), key[0], key[1], key[2])
