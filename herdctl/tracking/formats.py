"""The files herdctl writes and reads back: their names, MCAP topics, and JSON and CSV schemas; and the
colour of each controller, which every figure, animation and scene of it shares.

Writers (training, ``herdctl eval``, sweeps) and readers (the report, the registry, the benchmark) take every
name below from here, so a format is spelled once. The manifest's own schema is
:class:`herdctl.tracking.manifest.RunManifest`; a checkpoint's is :mod:`herdctl.tracking.checkpoint`.

A run folder (``runs/<date>/<time>-<name>/``)::

    manifest.json               MANIFEST
    logs/train.mcap             train_log_name(1); train-<n>.mcap after the (n-1)-th resume
        /train/run              TRAIN_RUN: the attempt (run id, attempt, the checkpoint it continues from)
        /train/metrics          TRAIN_METRICS: one message per PPO update
        /train/sb3              TRAIN_SB3: SB3's logger
        /train/eval             TRAIN_EVAL: the periodic evaluations (train.eval)
        /train/pretrain         TRAIN_PRETRAIN: the imitation warm start's epochs
        /train/episodes/<n>/scene   train_scene_topic(n): sampled episodes as foxglove.SceneUpdate
                                (protobuf), at the episode's start on the log's clock plus simulated time
    evals/<date>/<time>-<controller>/   an evaluation folder (a baseline's is a run folder of its own)

An evaluation folder::

    manifest.json               MANIFEST (kind eval)
    episodes.csv                EPISODES_CSV: a row per episode, EPISODE_, SHIELD_, HERD_COLUMNS
    summary.json                SUMMARY_JSON: SUMMARY_KEYS; "rows": one object per controller and drone count
    logs/eval.mcap              EVAL_LOG
        /eval/episodes          EVAL_EPISODES: one message per episode with its series (JSON arrays)
        /eval/scenes/<controller>/<drones>/<episode>   eval_scene_topic(...): foxglove.SceneUpdate per
                                sampled step (protobuf, foxglove-sdk's schema; eval.trajectory_episodes)
        /eval/steps/<controller>/<drones>/<episode>    eval_step_topic(...): the same steps' scalars,
                                STEP_FIELDS, one plain number per field (Foxglove's Plot panel plots them)

Time base of an evaluation's log: one clock for the whole file, on which the k-th episode the evaluation
writes (k = 0, 1, ...: herd size, then drone count, then scenario id, in the order the protocol plays them)
has the segment ``[episode_start_s(k, episode_s), episode_start_s(k, episode_s) + episode_s]``, where
``episode_s`` is the episode time limit (``eval.episode_seconds``), followed by EPISODE_GAP_S seconds of
nothing. Its ``/eval/episodes`` message is at the segment's start, its scene and step messages at the start
plus their simulated time, so episodes never overlap on Foxglove's timeline.

A sweep folder (``herdctl train -m``) holds ``sweep.json`` (SWEEP_JSON): ``{"jobs": [...]}``, one object per
job with SWEEP_JOB_KEYS.
"""

from __future__ import annotations

import re

MANIFEST = "manifest.json"
EPISODES_CSV = "episodes.csv"
SUMMARY_JSON = "summary.json"
SWEEP_JSON = "sweep.json"
EVAL_LOG = "eval.mcap"

# -- MCAP topics -------------------------------------------------------------------------------------------
TRAIN_RUN = "/train/run"
TRAIN_METRICS = "/train/metrics"
TRAIN_SB3 = "/train/sb3"
TRAIN_EVAL = "/train/eval"
TRAIN_PRETRAIN = "/train/pretrain"
EVAL_EPISODES = "/eval/episodes"
EVAL_SCENE_PREFIX = "/eval/scenes/"
EVAL_STEP_PREFIX = "/eval/steps/"
# The scores a /train/eval message can carry (its ``score_name``; per drone count ``drones_<n>/<name>``), each
# with what it is: the task picks one (herdctl.train.periodic_eval), and best.zip keeps its best.
EVAL_SCORES: dict[str, str] = {
    "effectiveness": "mean final effectiveness",
    "goal_fraction": "mean final share of the herd in the paddock",
}
# The fields of an /eval/steps message (herdctl.protocol.play's series of the same names): the
# effectiveness (% of the cows inside the drones' polygon by the winding number, paper section 4.2), the
# distance from the drones' centroid to the herd's (m), the closest two drones (m) and the closest drone to
# any cow (m); JSON null where not finite.
STEP_FIELDS: tuple[str, ...] = (
    "effectiveness",
    "centroid_distance",
    "min_drone_distance",
    "min_cow_distance",
)
# The live view (eval.live) streams the scene of the episode in play on LIVE_SCENE and its step scalars on
# LIVE_STEPS, on the file's time base (herdctl.evaluate.log.LiveStream); other topics as in the file.
LIVE_SCENE = "/eval/live/scene"
LIVE_STEPS = "/eval/live/steps"
# [s] between the end of one evaluation episode's time segment and the start of the next.
EPISODE_GAP_S = 10.0

_TRAIN_SCENE = re.compile(r"/train/episodes/(\d+)/scene")
_TRAIN_LOG = re.compile(r"train(?:-(\d+))?\.mcap")


def train_log_name(attempt: int) -> str:
    """The training log of attempt ``attempt`` (1: the first; each resume starts the next)."""
    return "train.mcap" if attempt == 1 else f"train-{attempt}.mcap"


def parse_train_log_name(name: str) -> int | None:
    """The attempt of a :func:`train_log_name`, else ``None``."""
    match = _TRAIN_LOG.fullmatch(name)
    return int(match.group(1) or 1) if match else None


def train_scene_topic(episode: int) -> str:
    """The topic of the ``episode``-th sampled training episode's Foxglove scene (1-based)."""
    return f"/train/episodes/{episode}/scene"


def parse_train_scene_topic(topic: str) -> int | None:
    """The episode number of a :func:`train_scene_topic`, else ``None``."""
    match = _TRAIN_SCENE.fullmatch(topic)
    return int(match.group(1)) if match else None


def eval_scene_topic(controller: str, drone_count: int, episode: int) -> str:
    """The topic of an evaluation episode's Foxglove scene."""
    return f"{EVAL_SCENE_PREFIX}{controller}/{drone_count}/{episode}"


def eval_step_topic(controller: str, drone_count: int, episode: int) -> str:
    """The topic of an evaluation episode's per-step scalars (STEP_FIELDS)."""
    return f"{EVAL_STEP_PREFIX}{controller}/{drone_count}/{episode}"


def episode_start_s(index: int, episode_s: float) -> float:
    """Where the ``index``-th episode (0-based) of an evaluation's log starts on its clock, in seconds:
    ``index * (episode_s + EPISODE_GAP_S)`` (see the module docstring).

    :param index: the episode's place in the order the evaluation writes them.
    :param episode_s: the episode time limit in seconds.
    """
    return index * (float(episode_s) + EPISODE_GAP_S)


def parse_eval_scene_topic(topic: str) -> tuple[str, int, int] | None:
    """``(controller, drone_count, episode)`` of an :func:`eval_scene_topic`, else ``None``."""
    if not topic.startswith(EVAL_SCENE_PREFIX):
        return None
    parts = topic[len(EVAL_SCENE_PREFIX) :].rsplit("/", 2)
    if len(parts) != 3 or not parts[1].isdigit() or not parts[2].isdigit():
        return None
    return parts[0], int(parts[1]), int(parts[2])


# -- episodes.csv ------------------------------------------------------------------------------------------
# One row per episode; the metrics are defined in :mod:`herdctl.protocol.episodes`.
EPISODE_COLUMNS: tuple[str, ...] = (
    "controller",
    "drone_count",
    "episode",
    "steps",
    "duration_s",
    "ending",
    "collided",
    "collision_step",
    "final_effectiveness",
    "peak_effectiveness",
    "mean_effectiveness",
    "first_nonzero_step",
    "peak_step",
    "unsafe_drone_steps",
    "unsafe_cow_steps",
    "min_drone_distance",
    "min_cow_distance",
    "fragmentation_final",
    "fragmentation_max",
    "centroid_distance_start",
    "centroid_distance_final",
    "convergence_step",
    "drone_range_final",
    "cattle_range_final",
    "evenness_final",
)
# The safety shield's columns, written after EPISODE_COLUMNS (readers of older tables, which lack them,
# need only EPISODE_COLUMNS).
SHIELD_COLUMNS: tuple[str, ...] = (
    "shield",
    "interventions",
    "intervened_drone_steps",
    "mean_change",
    "infeasible_steps",
)
# The herd's and the drive task's columns (issue 16), written after SHIELD_COLUMNS (tables written before
# them lack them).
HERD_COLUMNS: tuple[str, ...] = (
    "task",
    "herd_size",
    "max_cow_speed",
    "stray_cows",
    "goal_fraction_final",
    "goal_fraction_max",
    "goal_time_80_s",
    "goal_time_90_s",
    "goal_distance_final",
)

# -- summary.json ------------------------------------------------------------------------------------------
# The evaluation's settings, then "rows": :func:`herdctl.protocol.episodes.summarise` per controller and
# drone count. Folders of older revisions may lack any key but "rows".
SUMMARY_KEYS: tuple[str, ...] = (
    "controller",
    "split",
    "seed",
    "cattle",
    "task",
    "goal",
    "shield",
    "shield_config",
    "wall_s",
    "rows",
)
SUMMARY_ROWS = "rows"

# -- sweep.json --------------------------------------------------------------------------------------------
SWEEP_JOBS = "jobs"
# Per job: its overrides, run folder, status (completed | failed), error (or null) and returned value.
SWEEP_JOB_KEYS: tuple[str, ...] = ("overrides", "run_dir", "status", "error", "result")
