"""The paper's evaluation protocol (section 4.2): every controller, every drone count, the same episodes.

For each drone count the episodes are the first ``episodes`` scenarios of a split of the evaluation seed
(``dev``: ids ``0 .. episodes - 1``; ``test``: the held-out range, :data:`herdctl.world.scenario.SPLITS`), so
every controller and every drone count meets the same herds and the results pair up episode by episode. Worlds
run in batches; an episode ends as training's do (a collision, isolation or a lost herd terminates it, the
time limit truncates it), and a world that ended is frozen at its last state while its batch finishes.

Per step and episode the protocol records the effectiveness (winding number), centroid distance,
distribution ranges, drone evenness, the closest drone-drone and drone-cow distances, what the safety
shield did (drones whose command it changed, their total change, infeasible drones) and, at ``series_hz``,
the herd's fragmentation; with ``task=drive`` the share of the herd inside the goal paddock, and always the
fastest cow's speed and the herd's centroid (its path); :mod:`herdctl.protocol.episodes` turns the series
into the per-episode table.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field

import numpy as np

from herdctl import metrics
from herdctl.control.base import Controller
from herdctl.env import HerdingEnvCore
from herdctl.env.config import HerdingEnvConfig
from herdctl.world.scenario import split_ids

# Per-step series recorded for every episode, in this order.
SERIES: tuple[str, ...] = (
    "effectiveness",
    "centroid_distance",
    "drone_range",
    "cattle_range",
    "evenness",
    "min_drone_distance",
    "min_cow_distance",
    "shield_changed",  # drones whose command the shield changed in the step that led here
    "shield_change",  # m/s, the sum of those changes
    "shield_infeasible",  # drones whose shield QP was infeasible (the fallback flew)
    "goal_fraction",  # task=drive: share of the herd inside the goal paddock (NaN without a paddock)
    "max_cow_speed",  # m/s, the fastest cow (a stress proxy)
    "herd_x",  # m, the herd's centroid (its path to the goal)
    "herd_y",
)


@dataclass
class BatchResult:
    """The episodes of one batch at one drone count.

    :param drone_count: drones flying in every episode of the batch.
    :param scenario_ids: ``(k,)``.
    :param series: name -> ``(T, k)`` per-step values (NaN after an episode ended).
    :param fragmentation: ``(T_f, k)`` groups of cows, sampled every ``fragmentation_stride`` steps.
    :param steps: ``(k,)`` steps each episode lasted.
    :param ending: ``(k,)`` the name of how each episode ended.
    :param dt: seconds per step.
    :param n_slots: drone slots ``D``.
    :param trajectories: ``(T, k, D + n, 2)`` positions of drones (NaN where absent) then cows (only if
        recorded).
    :param shield: the safety shield's name (``off``, ``drones``, ``full``; :attr:`ShieldConfig.label`).
    :param goal_centre: ``(k, 2)`` each episode's goal paddock centre, m (task=drive; None without one).
    :param goal_radius: the paddock's radius, m (0 without one).
    :param stray_cows: ``(k,)`` cows lost at each episode's end (:func:`herdctl.metrics.stray_cows`; outside
        the largest group and, with a paddock, outside it).
    :param herd_size: cows in every episode of the batch.
    """

    drone_count: int
    scenario_ids: np.ndarray
    series: dict[str, np.ndarray]
    fragmentation: np.ndarray
    fragmentation_stride: int
    steps: np.ndarray
    ending: np.ndarray
    dt: float
    n_slots: int
    trajectories: np.ndarray | None = None
    extra: dict[str, float] = field(default_factory=dict)
    shield: str = "off"
    goal_centre: np.ndarray | None = None
    goal_radius: float = 0.0
    stray_cows: np.ndarray | None = None
    herd_size: int = 0


ControllerFactory = Callable[[HerdingEnvCore], Controller]


@dataclass(frozen=True)
class BatchProgress:
    """Where a batch stands after a step (what a progress display shows).

    :param drone_count: drones of the batch.
    :param first: index of its first episode among the drone count's (0-based).
    :param size: episodes in the batch.
    :param step: control steps played.
    :param horizon: the time limit, control steps (episodes that end sooner leave the batch shorter).
    :param ended: episodes of the batch that have ended.
    """

    drone_count: int
    first: int
    size: int
    step: int
    horizon: int
    ended: int


ProgressCallback = Callable[[BatchProgress], None]


@dataclass(frozen=True)
class BatchStep:
    """A batch's state after a control step, as :func:`run_batch` hands it to an observer (the live view).
    The arrays are the world's and the series' own, valid during the call only: copy what is kept.

    :param drone_count: drones of the batch.
    :param first: index of its first episode among the drone count's (0-based).
    :param scenario_ids: ``(k,)`` the batch's scenarios.
    :param recorded: whether the batch's trajectories are recorded (``trajectory_episodes``).
    :param step: control steps played (0: the episodes' start).
    :param dt: seconds per control step.
    :param alive: ``(k,)`` episodes still playing after this step (one that ended at it is not).
    :param drone_xy: ``(k, D, 2)`` drone positions, m; ``drone_mask`` ``(k, D)`` the flying slots.
    :param cattle_xy: ``(k, n, 2)`` cow positions, m (an ended episode's are frozen at its end).
    :param values: name -> ``(k,)`` this step's value of each of :data:`SERIES` (NaN once ended).
    """

    drone_count: int
    first: int
    scenario_ids: np.ndarray
    recorded: bool
    step: int
    dt: float
    alive: np.ndarray
    drone_xy: np.ndarray
    drone_mask: np.ndarray
    cattle_xy: np.ndarray
    values: dict[str, np.ndarray]


StepObserver = Callable[[BatchStep], None]


def eval_env_config(env: HerdingEnvConfig, drone_count: int) -> HerdingEnvConfig:
    """The environment of one drone count: that many drones always, success endings off (episodes run to
    their end or a failure, as in the paper)."""
    task = env.task
    termination = task.termination.without_success()
    drones = dataclasses.replace(
        task.drones, min=min(drone_count, env.world.drones.max), max=env.world.drones.max
    )
    task = dataclasses.replace(task, termination=termination, drones=drones)
    return dataclasses.replace(env, task=task)


def run_batch(
    make_controller: ControllerFactory,
    env: HerdingEnvConfig,
    drone_count: int,
    scenario_ids: np.ndarray,
    seed: int,
    series_hz: float = 10.0,
    record_trajectories: bool = False,
    progress: ProgressCallback | None = None,
    first: int = 0,
    observe: StepObserver | None = None,
) -> BatchResult:
    """Play the scenarios ``scenario_ids`` with ``drone_count`` drones under one controller; ``progress``
    (if given) hears after every step where the batch stands (``first``: the batch's first episode index),
    ``observe`` (if given) sees the start and every step's state (:class:`BatchStep`)."""
    ids = np.asarray(scenario_ids, dtype=np.int64)
    k = len(ids)
    core = HerdingEnvCore(eval_env_config(env, drone_count), k, seed)
    core.reset(scenario_ids=ids, drone_counts=drone_count)
    controller = make_controller(core)
    controller.reset(core.world)
    world = core.world
    max_speed = env.world.env.drone.max_speed
    horizon = core.max_steps
    series = {name: np.full((horizon + 1, k), np.nan) for name in SERIES}
    stride = max(1, int(round(env.world.env.control_hz / series_hz)))
    fragmentation = np.full((horizon // stride + 1, k), np.nan)
    trajectories = (
        np.full((horizon + 1, k, world.n_slots + world.n_cows, 2), np.nan) if record_trajectories else None
    )
    alive = np.ones(k, dtype=bool)
    steps = np.full(k, horizon, dtype=np.int64)
    ending = np.full(k, "time_limit", dtype=object)
    final_cows = np.zeros((k, world.n_cows, 2))  # each episode's last herd (a finished world is frozen)
    alpha_range = env.world.env.cattle.interaction_range

    def record(t: int) -> None:
        mask = world.drone_mask
        drones, cows = world.drone_pos, world.cattle_pos
        shield = world.shield_report  # of the step that led to t (zeros before the first)
        values = {
            "effectiveness": metrics.effectiveness(drones, cows, mask),
            "centroid_distance": metrics.centroid_distance(drones, cows, mask),
            "drone_range": metrics.distribution_range(drones, mask),
            "cattle_range": metrics.distribution_range(cows),
            "evenness": metrics.drone_evenness(drones, cows, mask),
            "min_drone_distance": metrics.min_drone_distance(drones, mask),
            "min_cow_distance": _min_cow_distance(drones, cows, mask),
            "shield_changed": shield.changed.sum(-1).astype(float),
            "shield_change": shield.change.sum(-1),
            "shield_infeasible": shield.infeasible.sum(-1).astype(float),
            "goal_fraction": (
                metrics.goal_fraction(cows, world.goal_centre, world.goal_radius)
                if world.has_goal
                else np.full(k, np.nan)
            ),
            "max_cow_speed": np.sqrt((world.cattle_vel * world.cattle_vel).sum(-1)).max(-1),
            "herd_x": cows[..., 0].mean(-1),
            "herd_y": cows[..., 1].mean(-1),
        }
        for name, value in values.items():
            series[name][t, alive] = value[alive]
        if t % stride == 0:
            fragmentation[t // stride, alive] = metrics.herd_fragmentation(cows)[alive]
        if trajectories is not None:
            trajectories[t, alive, : world.n_slots] = np.where(mask[..., None], drones, np.nan)[alive]
            trajectories[t, alive, world.n_slots :] = cows[alive]
        final_cows[alive] = cows[alive]

    def show(t: int) -> None:
        assert observe is not None
        values = {name: series[name][t] for name in SERIES}
        observe(
            BatchStep(
                drone_count=drone_count,
                first=first,
                scenario_ids=ids,
                recorded=record_trajectories,
                step=t,
                dt=env.world.env.dt,
                alive=alive,
                drone_xy=world.drone_pos,
                drone_mask=world.drone_mask,
                cattle_xy=world.cattle_pos,
                values=values,
            )
        )

    record(0)
    if observe is not None:
        show(0)
    for t in range(1, horizon + 1):
        command = controller.act(world)
        result = core.step(command / max_speed)
        record(t)
        ended = (result.terminated | result.truncated) & alive
        if ended.any():
            for w in np.flatnonzero(ended):
                steps[w] = t
                ending[w] = next(name for name, fired in result.endings.items() if fired[w])
            alive &= ~ended
        if observe is not None:
            show(t)
        if progress is not None:
            progress(BatchProgress(drone_count, first, k, t, horizon, int(k - alive.sum())))
        if not alive.any():
            break
    extra = {}
    stats = getattr(controller, "stats", None)
    if stats is not None and dataclasses.is_dataclass(stats):
        extra = {f"controller/{k}": float(v) for k, v in dataclasses.asdict(stats).items()}
    inside = metrics.inside_goal(final_cows, world.goal_centre, world.goal_radius) if world.has_goal else None
    stray = np.asarray(metrics.stray_cows(final_cows, alpha_range, inside)).reshape(k)
    goal_centre = world.goal_centre.copy() if world.has_goal else None
    controller.close()
    core.close()
    last = int(steps.max())
    return BatchResult(
        drone_count=drone_count,
        scenario_ids=ids,
        series={name: values[: last + 1] for name, values in series.items()},
        fragmentation=fragmentation[: last // stride + 1],
        fragmentation_stride=stride,
        steps=steps,
        ending=ending.astype(str),
        dt=env.world.env.dt,
        n_slots=world.n_slots,
        trajectories=None if trajectories is None else trajectories[: last + 1],
        extra=extra,
        shield=env.world.shield.label,
        goal_centre=goal_centre,
        goal_radius=world.goal_radius if world.has_goal else 0.0,
        stray_cows=stray,
        herd_size=world.n_cows,
    )


def _min_cow_distance(drones: np.ndarray, cows: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """``(W,)`` the closest any flying drone comes to any cow, m."""
    diff = drones[:, :, None, :] - cows[:, None, :, :]
    dist = np.sqrt((diff * diff).sum(-1)).min(-1)
    return np.where(mask, dist, np.inf).min(-1)


def run_protocol(
    make_controller: ControllerFactory,
    env: HerdingEnvConfig,
    drone_counts: tuple[int, ...],
    episodes: int,
    seed: int,
    batch_size: int = 100,
    series_hz: float = 10.0,
    trajectory_episodes: int = 0,
    split: str = "dev",
    progress: ProgressCallback | None = None,
    observe: StepObserver | None = None,
) -> Iterator[BatchResult]:
    """Every drone count x the first ``episodes`` scenarios of ``split``, ``batch_size`` worlds at a time;
    yields each batch. Trajectories are kept for the split's first ``trajectory_episodes`` episodes;
    ``progress`` hears after every step where the batch stands (:class:`BatchProgress`), ``observe`` sees
    every step's state (:class:`BatchStep`)."""
    for count in drone_counts:
        for start in range(0, episodes, batch_size):
            ids = split_ids(split, min(batch_size, episodes - start), first=start)
            yield run_batch(
                make_controller,
                env,
                count,
                ids,
                seed,
                series_hz=series_hz,
                record_trajectories=start < trajectory_episodes,
                progress=progress,
                first=start,
                observe=observe,
            )
