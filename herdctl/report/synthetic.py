"""Synthetic training runs and evaluation folders, written in exactly the files the report reads.

For the report's tests and benchmark, and to try ``herdctl report`` before anything has been trained. The
world is not simulated: a herd drifts, a few cows may stray, and the drones close from one side onto a ring
around it with a controller-dependent speed (:class:`ControllerProfile`); some episodes end in a drone-drone
collision. The per-step series are then computed from these positions with :mod:`herdctl.metrics`, and the
``episodes.csv`` row from the series, so every file agrees with every other as a real evaluation's would.

Files written (see :mod:`herdctl.report.inputs`): a run folder with ``manifest.json`` and
``logs/train.mcap`` (``train-<n>.mcap`` per resume); an evaluation folder with ``manifest.json`` (kind
``eval``), ``episodes.csv``, ``summary.json`` and ``logs/eval.mcap``; a sweep folder with ``sweep.json``.
"""

from __future__ import annotations

import csv
import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from herdctl import metrics
from herdctl.metrics import COLLISION_DISTANCE
from herdctl.report.train_data import REWARD_TERMS
from herdctl.tracking import McapLogWriter, RunFolder, RunStatus, formats
from herdctl.tracking.formats import EPISODE_COLUMNS as COLUMNS

SERIES_HZ = 10.0  # /eval/episodes samples
CONTROL_HZ = 60.0  # the environment's control rate (steps in episodes.csv)
MIN_COW_DISTANCE = 0.5  # m, closer than this a drone is unsafe to a cow
LEVEL_NAMES: tuple[str, ...] = (
    "formation-1",
    "formation-2",
    "formation-3",
    "approach-1",
    "approach-2",
    "herding-1",
    "herding-2",
)
SMALL_CHUNK = 16 * 1024  # bytes: several chunks even in small files, so a cut file keeps some of them


@dataclass(frozen=True)
class ControllerProfile:
    """How a synthetic controller herds.

    :param approach_s: time constant of the drones' approach to their ring slots, s.
    :param collision_rate: chance that an episode ends in a drone-drone collision.
    :param strays: mean number of cows that break away from the herd.
    :param ring_radius: radius of the drones' ring around the herd, m.
    :param jitter: standard deviation of the drones' position noise, m.
    """

    approach_s: float
    collision_rate: float
    strays: float
    ring_radius: float = 3.5
    jitter: float = 0.05


PROFILES: dict[str, ControllerProfile] = {
    "learned": ControllerProfile(approach_s=5.0, collision_rate=0.29, strays=0.6),
    "cbf": ControllerProfile(approach_s=8.0, collision_rate=0.0, strays=2.0),
}


class SyntheticEpisode(NamedTuple):
    """Positions of one synthetic episode, sampled at :data:`SERIES_HZ`.

    :param drones: ``(S, D, 2)`` m.
    :param cows: ``(S, C, 2)`` m.
    :param ending: ``"collision"`` or ``"time_limit"``.
    """

    drones: np.ndarray
    cows: np.ndarray
    ending: str


def synthetic_episode(
    scenario: np.random.Generator,
    controller: np.random.Generator,
    drone_count: int,
    profile: ControllerProfile,
    duration_s: float = 60.0,
    cows: int = 16,
) -> SyntheticEpisode:
    """One episode's positions: a drifting herd, strays, drones closing onto a ring, perhaps a collision.

    :param scenario: draws the herd and the drones' start (the same for every controller of a scenario).
    :param controller: draws what the controller changes: strays, position noise, a collision.
    """
    samples = int(round(duration_s * SERIES_HZ)) + 1
    t = np.arange(samples) / SERIES_HZ
    centre = scenario.uniform(-5.0, 5.0, 2) + np.outer(t, scenario.normal(0.0, 0.03, 2))  # (S, 2)
    offsets = scenario.normal(0.0, 1.0, (cows, 2))
    breath = 1.0 + 0.3 * np.exp(
        -(((t - 2 * profile.approach_s) / profile.approach_s) ** 2)
    )  # spread, then gather
    herd = centre[:, None, :] + offsets[None] * breath[:, None, None]
    strays = min(int(controller.poisson(profile.strays)), cows)
    if strays:
        away = controller.choice(cows, strays, replace=False)
        direction = offsets[away] / np.linalg.norm(offsets[away], axis=1, keepdims=True)
        start = controller.uniform(0.5, 2.0) * profile.approach_s
        herd[:, away] += np.maximum(t - start, 0.0)[:, None, None] * 0.25 * direction[None]
    herd += controller.normal(0.0, 0.03, herd.shape)
    side = scenario.uniform(0.0, 2 * math.pi)
    start_angles = side + np.linspace(-0.6, 0.6, drone_count)
    start = centre[0] + 15.0 * np.stack([np.cos(start_angles), np.sin(start_angles)], axis=1)
    slots = side + np.pi + 2 * np.pi * (np.arange(drone_count) + 0.5) / drone_count
    ring = profile.ring_radius * np.stack([np.cos(slots), np.sin(slots)], axis=1)
    target = centre[:, None, :] + ring[None]
    decay = np.exp(-t / profile.approach_s)[:, None, None]
    drones = (
        target
        + (start - target[0])[None] * decay
        + controller.normal(0.0, profile.jitter, (samples, drone_count, 2))
    )
    ending = "time_limit"
    if drone_count >= 2 and controller.random() < profile.collision_rate:
        end = int(controller.integers(int(0.1 * samples), int(0.8 * samples)))
        drones, herd = drones[: end + 1].copy(), herd[: end + 1]
        drones[-1, 1] = drones[-1, 0] + COLLISION_DISTANCE / 2
        ending = "collision"
    return SyntheticEpisode(drones, herd, ending)


def episode_metrics(drones: np.ndarray, cows: np.ndarray) -> dict[str, np.ndarray]:
    """The ``/eval/episodes`` series of an episode's positions ``(S, D, 2)`` and ``(S, C, 2)``."""
    diff = drones[:, :, None, :] - cows[:, None, :, :]
    return {
        "effectiveness": np.asarray(metrics.effectiveness(drones, cows), dtype=float),
        "centroid_distance": np.asarray(metrics.centroid_distance(drones, cows), dtype=float),
        "drone_range": np.asarray(metrics.distribution_range(drones), dtype=float),
        "cattle_range": np.asarray(metrics.distribution_range(cows), dtype=float),
        "evenness": np.asarray(metrics.drone_evenness(drones, cows), dtype=float),
        "min_drone_distance": np.asarray(metrics.min_drone_distance(drones), dtype=float),
        "min_cow_distance": np.hypot(diff[..., 0], diff[..., 1]).min(axis=(1, 2)),
    }


def _convergence(series: np.ndarray, band: float = 0.05) -> int:
    """First sample after which ``series`` stays within ``band x series[0]`` of its last value."""
    outside = np.flatnonzero(np.abs(series - series[-1]) > band * abs(series[0]))
    return int(outside[-1] + 1) if outside.size else 0


def episode_row(
    controller: str,
    drone_count: int,
    episode: int,
    series: Mapping[str, np.ndarray],
    ending: str,
    cows: np.ndarray,
) -> dict[str, Any]:
    """The ``episodes.csv`` row of an episode from its series (sample index x 6 = control step)."""
    per = int(round(CONTROL_HZ / SERIES_HZ))
    eff = series["effectiveness"]
    steps = (eff.size - 1) * per
    collided = ending == "collision"
    nonzero = np.flatnonzero(eff > 0)
    frag = np.asarray(metrics.herd_fragmentation(cows[::10]))
    row = {
        "controller": controller,
        "drone_count": drone_count,
        "episode": episode,
        "steps": steps,
        "duration_s": steps / CONTROL_HZ,
        "ending": ending,
        "collided": collided,
        "collision_step": steps if collided else -1,
        "final_effectiveness": 0.0 if collided else float(eff[-1]),
        "peak_effectiveness": float(eff.max()),
        "mean_effectiveness": float(eff.mean()),
        "first_nonzero_step": int(nonzero[0]) * per if nonzero.size else -1,
        "peak_step": int(np.argmax(eff)) * per if nonzero.size else -1,
        "unsafe_drone_steps": int((series["min_drone_distance"] < COLLISION_DISTANCE).sum()) * per,
        "unsafe_cow_steps": int((series["min_cow_distance"] < MIN_COW_DISTANCE).sum()) * per,
        "min_drone_distance": float(series["min_drone_distance"].min()),
        "min_cow_distance": float(series["min_cow_distance"].min()),
        "fragmentation_final": int(frag[-1]),
        "fragmentation_max": int(frag.max()),
        "centroid_distance_start": float(series["centroid_distance"][0]),
        "centroid_distance_final": float(series["centroid_distance"][-1]),
        "convergence_step": _convergence(series["centroid_distance"]) * per,
        "drone_range_final": float(series["drone_range"][-1]),
        "cattle_range_final": float(series["cattle_range"][-1]),
        "evenness_final": float(series["evenness"][-1]),
    }
    return {name: row[name] for name in COLUMNS}


def _summary_rows(rows: Sequence[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """``summary.json`` rows per controller and drone count (:func:`herdctl.protocol.episodes.summarise`)."""
    from herdctl.protocol.episodes import summarise

    return summarise([dict(r) for r in rows])


def write_episodes_csv(path: Path, rows: Sequence[Mapping[str, Any]]) -> None:
    """``episodes.csv`` with the :data:`COLUMNS` header."""
    with open(path, "w", newline="", encoding="utf-8") as fh:
        writer = csv.DictWriter(fh, fieldnames=list(COLUMNS))
        writer.writeheader()
        writer.writerows(rows)


def write_synthetic_eval(
    folder: str | Path,
    controller: str = "learned",
    *,
    drone_counts: Sequence[int] = (4, 6, 8, 10, 12),
    episodes: int = 20,
    seed: int = 0,
    duration_s: float = 60.0,
    scene_episodes: int = 2,
    profile: ControllerProfile | None = None,
    variant: int = 0,
    chunk_size: int = SMALL_CHUNK,
) -> Path:
    """Write an evaluation folder of one controller, as ``herdctl evaluate`` lays it out.

    :param folder: the folder to make (must not be a run yet).
    :param controller: its name; :data:`PROFILES` gives its behaviour unless ``profile`` is given.
    :param drone_counts: the drone counts evaluated.
    :param episodes: episodes per drone count (scenarios ``0 .. episodes - 1``).
    :param seed: the scenarios' seed: the same seed gives the same herds to every controller.
    :param duration_s: episode length, s.
    :param scene_episodes: the first this many episodes of each count also get their scenes recorded.
    :param profile: the controller's behaviour (default ``PROFILES[controller]``, else the learned one's).
    :param variant: another checkpoint (training seed) of the same controller: same herds, other outcomes.
    :param chunk_size: MCAP chunk size, bytes.
    :return: the folder.
    """
    profile = profile or PROFILES.get(controller, PROFILES["learned"])
    extra = {
        "controller": controller,
        "drone_counts": list(drone_counts),
        "episodes": episodes,
        "seed": seed,
        "checkpoint": None if controller == "cbf" else "checkpoints/final.zip",
    }
    run = RunFolder.create_at(folder, f"eval-{controller}", kind="eval", seed=seed, extra=extra)
    rows = []
    dt = 1.0 / SERIES_HZ
    with McapLogWriter(run.log_path(formats.EVAL_LOG), chunk_size=chunk_size) as log:
        log.register_json_channel(formats.EVAL_EPISODES, {"title": "herdctl.EvalEpisode", "type": "object"})
        clock = 0.0
        for count in drone_counts:
            for episode in range(episodes):
                # the herd depends on (seed, episode, count) only, the controller's part on its variant too
                scenario = np.random.default_rng([seed, episode, count])
                own = np.random.default_rng([seed, episode, count, _name_seed(controller), variant])
                ep = synthetic_episode(scenario, own, count, profile, duration_s)
                series = episode_metrics(ep.drones, ep.cows)
                row = episode_row(controller, count, episode, series, ep.ending, ep.cows)
                rows.append(row)
                message = {
                    "controller": controller,
                    "drone_count": count,
                    "episode": episode,
                    "dt": dt,
                    "steps": row["steps"],
                    "ending": ep.ending,
                    "series": {k: np.round(v, 4) for k, v in series.items()},
                }
                log.write(formats.EVAL_EPISODES, message, clock)
                if episode < scene_episodes:
                    topic = formats.eval_scene_topic(controller, count, episode)
                    for i in range(len(ep.drones)):
                        log.write_scene(topic, clock + i * dt, ep.drones[i], ep.cows[i])
                clock += duration_s
    write_episodes_csv(run.path / formats.EPISODES_CSV, rows)
    (run.path / formats.SUMMARY_JSON).write_text(
        json.dumps({formats.SUMMARY_ROWS: _summary_rows(rows)}, indent=2)
    )
    run.update(status=RunStatus.COMPLETED)
    return run.path


def _name_seed(name: str) -> int:
    return int.from_bytes(name.encode()[:8].ljust(8, b"\0"), "little") % (2**31)


def synthetic_metrics(
    rng: np.random.Generator, updates_per_level: int, levels: int, steps_per_update: int
) -> list[dict[str, Any]]:
    """Flat ``/train/metrics`` records of a run that climbs ``levels`` levels, ``updates_per_level`` each."""
    records = []
    steps = 0
    episodes_total = 0
    for level in range(levels):
        for u in range(updates_per_level):
            steps += steps_per_update
            progress = (u + 1) / updates_per_level
            ended = int(rng.integers(0, 4))
            episodes_total += ended
            record: dict[str, Any] = {
                "level": level + 1,
                "level_name": LEVEL_NAMES[level % len(LEVEL_NAMES)],
                "agent_steps": steps,
                "agent_steps_per_s": float(15000 + rng.normal(0, 500)),
                "success_rate": float(min(1.0, max(0.0, progress - 0.2 + rng.normal(0, 0.05)))),
                "level_episodes": (u + 1) * 2,
                "episodes": ended,
                "effectiveness": float(min(100.0, 20 * level + 30 * progress + rng.normal(0, 5)))
                if ended
                else None,
                "collisions": int(rng.integers(0, 2)),
                "failures": int(rng.integers(0, 3)),
            }
            for k, term in enumerate(REWARD_TERMS):
                record[f"reward/{term}"] = float(
                    0.05 * (k + 1) * progress + 0.02 * level + rng.normal(0, 0.01)
                )
            record["loss/value_loss"] = float(1.0 / (1 + steps / 1e5) + abs(rng.normal(0, 0.05)))
            record["loss/entropy_loss"] = float(-1.7 + 0.1 * progress)
            records.append(record)
    return records


def write_synthetic_run(
    folder: str | Path,
    name: str = "synthetic",
    *,
    seed: int = 0,
    levels: int = 7,
    updates_per_level: int = 20,
    steps_per_update: int = 2048,
    attempts: int = 1,
    resume_back: int = 5,
    scene_every: int = 10,
    overrides: Sequence[str] = (),
    chunk_size: int = SMALL_CHUNK,
    eval_every: int = 0,
) -> Path:
    """Write a training run folder as ``herdctl train`` lays it out.

    :param folder: the folder to make.
    :param name: the run's name.
    :param seed: the run's seed (also seeds the synthetic metrics).
    :param levels: curriculum levels climbed (at most 7 names, then they repeat).
    :param updates_per_level: PPO updates logged per level.
    :param steps_per_update: agent-steps per update.
    :param attempts: ``> 1`` writes ``train-<n>.mcap`` logs as resumes do: each attempt after the first
        starts ``resume_back`` updates before the previous attempt's last (from its last checkpoint).
    :param resume_back: updates an attempt repeats of the previous one.
    :param scene_every: every this many updates a sampled episode's scene is written (0: none).
    :param overrides: the run's Hydra overrides (recorded in the manifest; seed is added).
    :param chunk_size: MCAP chunk size, bytes.
    :param eval_every: every this many updates a periodic evaluation goes to ``/train/eval``
        (:func:`synthetic_eval`; 0: none, as with ``train.eval.every=0``).
    :return: the folder.
    """
    rng = np.random.default_rng(seed)
    records = synthetic_metrics(rng, updates_per_level, levels, steps_per_update)
    all_overrides = [*overrides, f"seed={seed}"]
    run = RunFolder.create_at(folder, name, seed=seed, overrides=all_overrides)
    bounds = _attempt_bounds(len(records), attempts, resume_back)
    for attempt, (lo, hi) in enumerate(bounds, start=1):
        log_name = formats.train_log_name(attempt)
        with McapLogWriter(run.log_path(log_name), chunk_size=chunk_size) as log:
            for i in range(lo, hi):
                log.write_metrics(formats.TRAIN_METRICS, records[i], float(i))
                log.write_metrics(
                    formats.TRAIN_SB3,
                    {"step": records[i]["agent_steps"], "train/value_loss": records[i]["loss/value_loss"]},
                    float(i),
                )
                if eval_every and i % eval_every == eval_every - 1:
                    log.write_metrics(
                        formats.TRAIN_EVAL, synthetic_eval(records[i], i // eval_every), float(i)
                    )
                if scene_every and i % scene_every == scene_every - 1:
                    ep = synthetic_episode(rng, rng, 8, PROFILES["learned"], duration_s=20.0)
                    topic = formats.train_scene_topic(i // scene_every + 1)
                    for k in range(0, len(ep.drones), 2):
                        log.write_scene(topic, float(i) + k / SERIES_HZ, ep.drones[k], ep.cows[k])
        if attempt < len(bounds):
            run.update(status=RunStatus.INTERRUPTED)
            run = RunFolder.resume(run.path)
    last = records[-1]
    run.update(
        status=RunStatus.COMPLETED,
        level=last["level"] - 1,
        level_name=last["level_name"],
        timesteps=last["agent_steps"],
    )
    return run.path


def synthetic_eval(record: Mapping[str, Any], k: int) -> dict[str, Any]:
    """The ``k``-th (0-based) ``/train/eval`` record of a synthetic run at ``record``'s agent-steps: the
    effectiveness at 8 drones climbs towards 95 % with a dip every third point, 12 s of training per
    evaluation interval (a function of ``k`` alone, so an attempt that repeats a point logs the same)."""
    climb = float(95.0 * (1.0 - np.exp(-(k + 1) / 3.0)) - (10.0 if k % 3 == 2 else 0.0))
    return {
        "agent_steps": int(record["agent_steps"]),
        "wall_s": 12.0 * (k + 1),
        "evals_wall_s": 1.5 * k,
        "evaluation": k + 1,
        "effectiveness": climb,
        "best_at": 8,
        "eval_s": 1.5,
        "split": "dev",
        "seed": 1000,
        "episodes": 20,
        "first_scenario": 0,
        "last_scenario": 19,
        "episode_seconds": 80.0,
        "shield": "drones",
        "drone_counts": [8],
        "drones_8": {"effectiveness": climb, "collisions": k % 2, "centroid_distance": 1.0},
    }


def _attempt_bounds(n: int, attempts: int, back: int) -> list[tuple[int, int]]:
    """Record ranges ``[lo, hi)`` of each attempt; attempt k+1 starts ``back`` records before k ended."""
    if attempts < 1:
        raise ValueError(f"attempts={attempts!r} is out of range: allowed >= 1")
    edges = np.linspace(0, n, attempts + 1).round().astype(int)
    return [(max(0, int(edges[k]) - (back if k else 0)), int(edges[k + 1])) for k in range(attempts)]


def write_synthetic_sweep(
    folder: str | Path, seeds: Sequence[int] = (0, 1), failed: int = 0, **run_kwargs: Any
) -> Path:
    """Write a sweep folder: job folders ``0/``, ``1/``, ... with runs of the given seeds, then ``failed``
    failed jobs that left no run, and ``sweep.json`` indexing them."""
    folder = Path(folder)
    jobs = []
    for i, seed in enumerate(seeds):
        path = write_synthetic_run(folder / str(i), f"job{i}", seed=seed, **run_kwargs)
        jobs.append(
            {
                "overrides": [f"seed={seed}"],
                "run_dir": str(path),
                "status": "completed",
                "error": None,
                "result": {"level": 7},
            }
        )
    for j in range(failed):
        i = len(seeds) + j
        jobs.append(
            {
                "overrides": [f"seed={100 + j}"],
                "run_dir": str(folder / str(i)),
                "status": "failed",
                "error": "ConfigError: synthetic failure",
                "result": None,
            }
        )
    folder.mkdir(parents=True, exist_ok=True)
    (folder / formats.SWEEP_JSON).write_text(json.dumps({formats.SWEEP_JOBS: jobs}, indent=2))
    return folder
