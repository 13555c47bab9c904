"""What ``herdctl eval`` writes to its MCAP log (``logs/eval.mcap``) and serves to the live view: the
``/eval/episodes`` and ``/eval/steps`` schemas, a batch of episodes' messages (:func:`log_batch`) and the
live view's stream of the batch in play (:class:`LiveStream`)."""

from __future__ import annotations

import json
from typing import Any

import numpy as np
from foxglove import Schema as FoxgloveSchema

from herdctl.evaluate.config import EvalConfig
from herdctl.protocol.play import SERIES, BatchResult, BatchStep
from herdctl.tracking import McapLogWriter, formats
from herdctl.tracking.formats import HERD_COLUMNS, SHIELD_COLUMNS, STEP_FIELDS
from herdctl.tracking.foxglove import SceneStyle, scene_schema, scene_update
from herdctl.tracking.live import LiveView
from herdctl.tracking.mcap_log import json_schema, seconds_to_ns
from herdctl.world.scenario import SPLITS

# JSON schema of an /eval/episodes message.
EPISODE_SCHEMA: dict[str, Any] = {
    "title": "herdctl.eval.Episode",
    "type": "object",
    "properties": {
        "controller": {"type": "string"},
        "drone_count": {"type": "integer"},
        "episode": {"type": "integer", "description": "scenario id of the evaluation seed (in its split)"},
        "dt": {"type": "number", "description": "seconds between series samples"},
        "steps": {"type": "integer", "description": "control steps the episode lasted"},
        "ending": {"type": "string"},
        "herd_size": {"type": "integer", "description": "cows in the episode"},
        "shield": {
            "type": "object",
            "description": "the safety shield that was on and what it did in the episode",
            "properties": {
                "name": {"type": "string"},
                "interventions": {"type": "integer"},
                "intervened_drone_steps": {"type": "integer"},
                "mean_change": {"type": "number"},
                "infeasible_steps": {"type": "integer"},
            },
        },
        "series": {
            "type": "object",
            "properties": {name: {"type": "array", "items": {"type": ["number", "null"]}} for name in SERIES},
        },
        "goal": {
            "type": ["object", "null"],
            "description": "task=drive: the goal paddock (centre x, y and radius, m) and the episode's goal "
            "metrics (episodes.csv's HERD_COLUMNS); null without a paddock",
        },
    },
}


# JSON schema of an /eval/steps message: plain numbers Foxglove's Plot panel plots (formats.STEP_FIELDS).
STEP_SCHEMA: dict[str, Any] = {
    "title": "herdctl.eval.Step",
    "type": "object",
    "properties": {
        "effectiveness": {
            "type": ["number", "null"],
            "description": "% of the herd inside the drones' polygon",
        },
        "centroid_distance": {"type": ["number", "null"], "description": "m, drones' centroid to the herd's"},
        "min_drone_distance": {"type": ["number", "null"], "description": "m, the closest two drones"},
        "min_cow_distance": {"type": ["number", "null"], "description": "m, the closest drone to any cow"},
    },
}


def live_channels() -> list[tuple[str, Any, str]]:
    """The live view's channels, advertised before its server starts so a client can subscribe to them all
    on connecting (herdctl.tracking.live)."""
    return [
        (formats.LIVE_SCENE, scene_schema(), "protobuf"),
        (formats.LIVE_STEPS, json_schema(STEP_SCHEMA), "json"),
        (formats.EVAL_EPISODES, json_schema(EPISODE_SCHEMA), "json"),
    ]


class LiveStream:
    """What the live view (``eval.live=true``) serves: the batch in play, step by step, and the MCAP log's
    other messages as they are written.

    As a :data:`herdctl.protocol.play.StepObserver` it sends the scene (``foxglove.SceneUpdate``, on
    :data:`~herdctl.tracking.formats.LIVE_SCENE`) and the step scalars (on
    :data:`~herdctl.tracking.formats.LIVE_STEPS`) of the batch's first episode, if the batch is recorded
    (``eval.trajectory_episodes``): at its start, every ``round(control_hz / eval.live_hz)``-th control step
    and at its end, on the log's time base (the episode's segment, :func:`formats.episode_start_s`). One
    episode at a time: every scene replaces the last in Foxglove, and a batch plays its episodes together;
    the batch's other recorded episodes are in the MCAP file. Nothing is encoded while no client is
    subscribed to a live topic.

    As the log's mirror (:meth:`herdctl.tracking.McapLogWriter.mirror_to`) it serves every message but the
    recorded scenes and step scalars (``/eval/scenes/...``, ``/eval/steps/...``), which it has streamed
    already as they played: ``/eval/episodes`` at each batch's end.

    :param live: the live view's server.
    :param controller: the controller's name (the scenes' colours and metadata).
    :param ev: the evaluation's settings (``live_hz``).
    :param episode_s: seconds of an episode's time segment (the protocol's episode length).
    :param control_hz: control steps per simulated second.
    """

    def __init__(
        self, live: LiveView, controller: str, ev: EvalConfig, episode_s: float, control_hz: float
    ) -> None:
        self.live = live
        self.controller = controller
        self.episode_s = float(episode_s)
        self.stride = max(1, int(round(control_hz / ev.live_hz)))  # control steps between scenes
        self.style = SceneStyle.for_controller(controller)
        self.first_index = 0  # episodes logged before the batch in play: its first segment
        self.scene_schema = scene_schema()
        self.step_schema = json_schema(STEP_SCHEMA)
        self._following = False  # whether the batch's first episode is still being sent

    def __call__(self, step: BatchStep) -> None:
        """Send the batch's first episode's scene and scalars at this step if one is due.

        :param step: the batch's state after a control step (:class:`herdctl.protocol.play.BatchStep`).
        """
        if step.step == 0:
            self._following = step.recorded
        if not self._following:
            return
        ended = not bool(step.alive[0])
        if ended:
            self._following = False  # its last state, then nothing until the next batch
        elif step.step % self.stride:
            return
        want_scene = self.live.subscribed(formats.LIVE_SCENE)
        want_steps = self.live.subscribed(formats.LIVE_STEPS)
        if not (want_scene or want_steps):
            return
        time_ns = seconds_to_ns(
            formats.episode_start_s(self.first_index, self.episode_s) + step.step * step.dt
        )
        if want_scene:
            mask = step.drone_mask[0]
            meta = {
                "controller": self.controller,
                "drones": step.drone_count,
                "episode": int(step.scenario_ids[0]),
            }
            scene = scene_update(time_ns, step.drone_xy[0], step.cattle_xy[0], mask, self.style, meta)
            self.live.log(formats.LIVE_SCENE, self.scene_schema, "protobuf", scene.encode(), time_ns)
        if want_steps:
            values = {name: _finite_value(step.values[name][0]) for name in STEP_FIELDS}
            data = json.dumps(values).encode()
            self.live.log(formats.LIVE_STEPS, self.step_schema, "json", data, time_ns)

    def log(
        self, topic: str, schema: FoxgloveSchema, message_encoding: str, data: bytes, log_time_ns: int
    ) -> None:
        """A message the MCAP log wrote (``MessageSink``): served unless it is a recorded scene or step."""
        if topic.startswith((formats.EVAL_SCENE_PREFIX, formats.EVAL_STEP_PREFIX)):
            return
        self.live.log(topic, schema, message_encoding, data, log_time_ns)


def log_batch(
    mcap: McapLogWriter,
    batch: BatchResult,
    rows: list[dict[str, Any]],
    controller: str,
    ev: EvalConfig,
    first_index: int,
    episode_s: float,
) -> None:
    """Log a batch's episodes: episode ``j`` on the time segment ``first_index + j``
    (:func:`formats.episode_start_s`, ``episode_s`` long), its scenes and step scalars if it is recorded."""
    stride = batch.fragmentation_stride
    first_id = SPLITS[ev.split].start
    style = SceneStyle.for_controller(controller)
    for j, episode in enumerate(batch.scenario_ids.tolist()):
        start_s = formats.episode_start_s(first_index + j, episode_s)
        row = rows[j]
        last = int(batch.steps[j])
        series = {name: _finite(batch.series[name][: last + 1 : stride, j]) for name in SERIES}
        mcap.write(
            formats.EVAL_EPISODES,
            {
                "controller": controller,
                "drone_count": batch.drone_count,
                "episode": int(episode),
                "dt": batch.dt * stride,
                "steps": last,
                "ending": str(batch.ending[j]),
                "herd_size": batch.herd_size,
                "shield": {"name": row["shield"], **{name: row[name] for name in SHIELD_COLUMNS[1:]}},
                "series": series,
                "goal": _goal_record(batch, j, row),
            },
            start_s,
        )
        if batch.trajectories is not None and episode - first_id < ev.trajectory_episodes:
            topic = formats.eval_scene_topic(controller, batch.drone_count, episode)
            step_topic = formats.eval_step_topic(controller, batch.drone_count, episode)
            mcap.register_json_channel(step_topic, STEP_SCHEMA)
            meta = {"controller": controller, "drones": batch.drone_count, "episode": episode}
            for i, t in enumerate(range(0, last + 1, stride)):
                frame = batch.trajectories[t, j]
                drones, cows = frame[: batch.n_slots], frame[batch.n_slots :]
                mask = ~np.isnan(drones[:, 0])
                at = start_s + t * batch.dt
                mcap.write_scene(
                    topic, at, np.nan_to_num(drones), cows, drone_mask=mask, style=style, metadata=meta
                )
                mcap.write(step_topic, {name: series[name][i] for name in STEP_FIELDS}, at)


def _goal_record(batch: BatchResult, j: int, row: dict[str, Any]) -> dict[str, Any] | None:
    """Episode ``j``'s goal paddock and its goal metrics for its /eval/episodes message (None: none)."""
    if batch.goal_centre is None:
        return None
    return {
        "x": float(batch.goal_centre[j, 0]),
        "y": float(batch.goal_centre[j, 1]),
        "radius": float(batch.goal_radius),
        **{name: row[name] for name in HERD_COLUMNS if name != "task"},
    }


def _finite(values: np.ndarray) -> list[float | None]:
    return [_finite_value(v) for v in values]


def _finite_value(value: float) -> float | None:
    return None if not np.isfinite(value) else round(float(value), 4)
