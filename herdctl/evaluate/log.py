"""What ``herdctl eval`` writes to its MCAP log (``logs/eval.mcap``) and serves to the live view: the
``/eval/episodes`` and ``/eval/steps`` schemas and a batch of episodes' messages (:func:`log_batch`)."""

from __future__ import annotations

from typing import Any

import numpy as np

from herdctl.evaluate.config import EvalConfig
from herdctl.protocol.play import SERIES, BatchResult
from herdctl.tracking import McapLogWriter, formats
from herdctl.tracking.formats import HERD_COLUMNS, SHIELD_COLUMNS, STEP_FIELDS
from herdctl.tracking.foxglove import SceneStyle, scene_schema
from herdctl.tracking.mcap_log import json_schema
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


# The live view serves every recorded episode's scene and steps on one topic each (herdctl.tracking.live).
LIVE_TOPICS = {formats.EVAL_SCENE_PREFIX: formats.LIVE_SCENE, formats.EVAL_STEP_PREFIX: formats.LIVE_STEPS}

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
    return [None if not np.isfinite(v) else round(float(v), 4) for v in values]
