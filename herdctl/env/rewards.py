"""Rewards: the paper's formulas as pure functions (eq. 2-7; the authors' simple spacing; the terminal
bonus of section 4.1) and the per-drone terms batched over worlds, ``(W, D)``; herdctl's ring preset terms.
How they add up to a drone's reward is :mod:`herdctl.env.reward_model`.

To change a term, edit its function here and its keys in ``conf/reward/`` (schema
:class:`herdctl.env.config.RewardConfig`). Nothing here keeps state: every function is a function of its
arguments, so a step's reward can be recomputed from the step's geometry. The public functions take each
parameter by keyword; one left out is the paper preset's (``conf/reward/paper.yaml``).
"""

from __future__ import annotations

import dataclasses
import functools
from typing import TypeVar

import numpy as np

from herdctl.env.config import (
    DroneCattleSpacingConfig,
    DroneDroneSpacingConfig,
    SimpleSpacingConfig,
    TerminalBonusConfig,
    paper_reward,
)

# A parameter dataclass of one reward term.
P = TypeVar("P", DroneCattleSpacingConfig, DroneDroneSpacingConfig, SimpleSpacingConfig)

ArrayLike = np.ndarray | float


def _out(value: np.ndarray) -> np.ndarray:
    """A NumPy scalar for 0-d results, the array otherwise."""
    return value[()] if value.ndim == 0 else value


def _given(defaults: P, **values: float | None) -> P:
    """``defaults`` with the parameters a caller gave (those not None) in their place."""
    values = {name: value for name, value in values.items() if value is not None}
    return dataclasses.replace(defaults, **values) if values else defaults


# -- paper eq. (2)-(3): drone-cattle spacing -----------------------------------------------------------------
# The public functions take each parameter by keyword; one left out (None) is the paper preset's
# (herdctl.env.config.paper_reward: conf/reward/paper.yaml, the paper's section 4.1 values).
def drone_cattle_continuity(
    *,
    a: float | None = None,
    b: float | None = None,
    c: float | None = None,
    k: float | None = None,
    d: float | None = None,
    r0: float | None = None,
    lam: float | None = None,
) -> float:
    """Paper eq. (3): the C that makes eq. (2) continuous at ``r0``.

    ``C = (A exp(-(r0 - d)^2 / (2 c^2)) - B exp(-r0^2 / (2 k^2))) / exp(-lambda r0)``; parameters left
    out are the paper's (``conf/reward/paper.yaml``).
    """
    p = _given(paper_reward().drone_cattle, a=a, b=b, c=c, k=k, d=d, r0=r0, lam=lam)
    return _continuity(p)


@functools.lru_cache(maxsize=64)  # a constant of the parameters, asked for every step
def _continuity(p: DroneCattleSpacingConfig) -> float:
    near = p.a * np.exp(-((p.r0 - p.d) ** 2) / (2.0 * p.c * p.c)) - p.b * np.exp(
        -(p.r0 * p.r0) / (2.0 * p.k * p.k)
    )
    return float(near / np.exp(-p.lam * p.r0))


def drone_cattle_spacing(
    r: ArrayLike,
    *,
    a: float | None = None,
    b: float | None = None,
    c: float | None = None,
    k: float | None = None,
    d: float | None = None,
    r0: float | None = None,
    lam: float | None = None,
) -> np.ndarray:
    """Paper eq. (2), the repulsion-attraction reward of a drone at distance ``r`` (m) from a cow.

    ``f(r) = A exp(-(r - d)^2 / (2 c^2)) - B exp(-r^2 / (2 k^2))`` for ``r <= r0``, ``C exp(-lambda r)``
    beyond, with ``C`` from eq. (3) (:func:`drone_cattle_continuity`). Parameters left out are the paper's
    (``conf/reward/paper.yaml``: section 4.1), which peak at about +1.25 near 0.9 m and give about -0.67
    at 0.

    :param r: distances, any shape, m.

    :return: ``f(r)``, the shape of ``r`` (unnormalised).
    """
    return _drone_cattle(r, _given(paper_reward().drone_cattle, a=a, b=b, c=c, k=k, d=d, r0=r0, lam=lam))


def _drone_cattle(r: ArrayLike, p: DroneCattleSpacingConfig) -> np.ndarray:
    r = np.asarray(r, dtype=float)
    near = p.a * np.exp(-((r - p.d) ** 2) / (2.0 * p.c * p.c)) - p.b * np.exp(-(r * r) / (2.0 * p.k * p.k))
    far = _continuity(p) * np.exp(-p.lam * r)
    return _out(np.where(r <= p.r0, near, far))


# -- paper eq. (4)-(7): drone-drone spacing ------------------------------------------------------------------
def drone_drone_attraction(
    r: ArrayLike, *, d_star: float | None = None, sigma: float | None = None
) -> np.ndarray:
    """Paper eq. (5): ``G(r) = exp(-((r - d*) / sigma)^2 / 2)``, 1 at the desired distance ``d*``
    (parameters left out: the paper's)."""
    p = _given(paper_reward().drone_drone, d_star=d_star, sigma=sigma)
    return _attraction(np.asarray(r, dtype=float), p)


def _attraction(r: np.ndarray, p: DroneDroneSpacingConfig) -> np.ndarray:
    z = (r - p.d_star) / p.sigma
    return _out(np.exp(-0.5 * z * z))


def drone_drone_collision(
    r: ArrayLike, *, r_coll: float | None = None, p_coll: float | None = None
) -> np.ndarray:
    """Paper eq. (6): ``C(r) = -P_coll (1 - r / r_coll)`` below ``r_coll``, 0 beyond (parameters left out:
    the paper preset's).

    Written as ``-P_coll max(0, 1 - r / r_coll)``, the same function (both pieces are 0 at ``r_coll``).
    """
    p = _given(paper_reward().drone_drone, r_coll=r_coll, p_coll=p_coll)
    return _collision(np.asarray(r, dtype=float), p)


def _collision(r: np.ndarray, p: DroneDroneSpacingConfig) -> np.ndarray:
    return _out(-p.p_coll * np.maximum(1.0 - r / p.r_coll, 0.0))


def drone_drone_long_range(
    r: ArrayLike, *, r_l: float | None = None, r_max: float | None = None
) -> np.ndarray:
    """Paper eq. (7): ``L(r) = -(r - r_L) / (r_max - r_L)`` beyond ``r_L``, 0 below; -1 at ``r_max``
    (parameters left out: the paper preset's).

    Written as ``-max(0, r - r_L) / (r_max - r_L)``, the same function.
    """
    p = _given(paper_reward().drone_drone, r_l=r_l, r_max=r_max)
    return _long_range(np.asarray(r, dtype=float), p)


def _long_range(r: np.ndarray, p: DroneDroneSpacingConfig) -> np.ndarray:
    return _out(np.maximum(r - p.r_l, 0.0) * (-1.0 / (p.r_max - p.r_l)))


def drone_drone_spacing(
    r: ArrayLike,
    *,
    d_star: float | None = None,
    sigma: float | None = None,
    r_coll: float | None = None,
    p_coll: float | None = None,
    r_l: float | None = None,
    r_max: float | None = None,
    long_range_gain: float | None = None,
    distance_bonus: float | None = None,
) -> np.ndarray:
    """Paper eq. (4): ``R(r) = G(r) + C(r) + L(r)`` (eq. 5-7) for two drones ``r`` metres apart.

    The paper gives ``d* = 0.8``, ``sigma = 0.25``, ``r_coll = 0.3``, ``r_L = 1.5`` (section 4.1) but not
    ``P_coll`` or ``r_max``. The paper preset (``conf/reward/paper.yaml``), whose values a parameter left out
    takes, fills them from the authors' code (``CattleAviary.DroneSpacingRewardFunction``): ``P_coll = 1``,
    so two drones on top of each other score ``G(0) - 1 = -0.994``, the bottom of the normalised range,
    and ``r_max = 5`` m, where ``L`` reaches -1 (herdctl's ring preset: 8 m, the isolation distance).
    ``R`` then peaks at ``1`` at ``r = d*``.

    The authors' code departs from eq. (4) in two ways, both off in the paper preset: it scales ``L`` by
    ``long_range_gain`` (0.3) and adds ``distance_bonus * (1 - |r - d*|)`` (0.1).

    :param r: distances, any shape, m.

    :return: ``R(r)``, the shape of ``r`` (unnormalised).
    """
    p = _given(
        paper_reward().drone_drone,
        d_star=d_star,
        sigma=sigma,
        r_coll=r_coll,
        p_coll=p_coll,
        r_l=r_l,
        r_max=r_max,
        long_range_gain=long_range_gain,
        distance_bonus=distance_bonus,
    )
    return _drone_drone(r, p)


def _drone_drone(r: ArrayLike, p: DroneDroneSpacingConfig) -> np.ndarray:
    r = np.asarray(r, dtype=float)
    total = _attraction(r, p) + _collision(r, p) + p.long_range_gain * _long_range(r, p)
    if p.distance_bonus:
        total = total + p.distance_bonus * (1.0 - np.abs(r - p.d_star))
    return _out(np.asarray(total))


def simple_spacing(
    r: ArrayLike,
    *,
    d_star: float | None = None,
    tolerance: float | None = None,
    max_range: float | None = None,
) -> np.ndarray:
    """The authors' code's piecewise-linear spacing reward (``CattleAviary.SimpleSpacingReward``; not in the
    paper): +1 within ``[d* (1 - tolerance), d* (1 + tolerance)]``, linear from -1 at ``r = 0`` to +1 at the
    lower bound, and from +1 at the upper bound to -1 at ``max_range`` (and on down beyond it). Parameters
    left out are the paper preset's (``reward.drone_drone.d_star``, ``reward.drone_drone_simple``)."""
    paper = paper_reward()
    p = _given(paper.drone_drone_simple, tolerance=tolerance, max_range=max_range)
    return _simple(r, paper.drone_drone.d_star if d_star is None else d_star, p)


def _simple(r: ArrayLike, d_star: float, p: SimpleSpacingConfig) -> np.ndarray:
    r = np.asarray(r, dtype=float)
    lower, upper = d_star * (1.0 - p.tolerance), d_star * (1.0 + p.tolerance)
    near = -1.0 + 2.0 * r / lower
    far = 1.0 - 2.0 * (r - upper) / (p.max_range - upper)
    return _out(np.where(r < lower, near, np.where(r > upper, far, 1.0)))


# -- normalisation -------------------------------------------------------------------------------------------
def peak_value(fn, r_max: float = 20.0, resolution: float = 1e-4) -> float:
    """The largest value of ``fn(r)`` over ``0 <= r <= r_max`` on a grid of the given resolution (m)."""
    grid = np.linspace(0.0, r_max, int(round(r_max / resolution)) + 1)
    return float(np.max(fn(grid)))


def drone_cattle_peak(p: DroneCattleSpacingConfig) -> float:
    """Peak of eq. (2) over r >= 0 for the parameters ``p`` (the normaliser of the drone-cattle term)."""
    return peak_value(lambda r: _drone_cattle(r, p))


def drone_drone_peak(p: DroneDroneSpacingConfig) -> float:
    """Peak of eq. (4) over r >= 0 for the parameters ``p`` (the normaliser of the drone-drone term)."""
    return peak_value(lambda r: _drone_drone(r, p), r_max=max(20.0, 2.0 * p.d_star))


def normalise(value: np.ndarray, peak: float | None) -> np.ndarray:
    """``clip(value / peak, -1, 1)``: the peak maps to +1 (section 3.3's normalisation to [-1, 1]); with
    ``peak=None`` the raw value (the authors' code)."""
    return value if peak is None else np.clip(value / peak, -1.0, 1.0)


# -- per-drone terms, batched --------------------------------------------------------------------------------
def drone_drone_term(
    distance: np.ndarray, valid: np.ndarray, p: DroneDroneSpacingConfig, peak: float | None
) -> np.ndarray:
    """Normalised drone-drone term ``(W, D)``: mean of eq. (4) over each drone's valid nearest neighbours.

    :param distance: ``(W, D, K)`` distances to the ``K`` nearest other drones, nearest first, m.
    :param valid: ``(W, D, K)`` bool, False where fewer than ``K`` other drones fly (those entries are
        ignored).
    :param p: the eq. (4)-(7) parameters.
    :param peak: :func:`drone_drone_peak` of ``p`` (None: raw values).
    """
    r = np.where(valid, distance, 0.0)
    value = normalise(_drone_drone(r, p), peak) * valid
    return value.sum(-1) / np.maximum(valid.sum(-1), 1)


def simple_spacing_term(
    distance: np.ndarray, valid: np.ndarray, d_star: float, p: SimpleSpacingConfig
) -> np.ndarray:
    """The authors' simple spacing term ``(W, D)``: mean of :func:`simple_spacing` over the valid neighbours.

    :param distance: ``(W, D, K)`` distances to the ``K`` nearest other drones, nearest first, m.
    :param valid: ``(W, D, K)`` bool, which of those exist.
    :param d_star: desired distance, m.
    :param p: tolerance and range.
    """
    r = np.where(valid, distance, 0.0)
    value = _simple(r, d_star, p) * valid
    return value.sum(-1) / np.maximum(valid.sum(-1), 1)


def team_mean(term: np.ndarray, maskf: np.ndarray) -> np.ndarray:
    """``(W, D)``: every flying drone gets the mean of ``term`` over its world's flying drones (0 padded)."""
    mean = (term * maskf).sum(-1) / np.maximum(maskf.sum(-1), 1.0)
    return mean[:, None] * maskf


def drone_cattle_term(distance: np.ndarray, p: DroneCattleSpacingConfig, peak: float | None) -> np.ndarray:
    """Normalised drone-cattle term ``(W, D)``: mean of eq. (2) over each drone's nearest cows.

    :param distance: ``(W, D, m)`` distances to the ``m = nearest_cows`` nearest cows, m.
    :param p: the eq. (2)-(3) parameters.
    :param peak: :func:`drone_cattle_peak` of ``p`` (None: raw values).
    """
    value = _drone_cattle(distance, p)
    return normalise(value, peak).mean(-1)


def centroid_progress(
    distance: ArrayLike, previous: ArrayLike, max_change: float, gain: float = 1.0
) -> np.ndarray:
    """Section 3.3's centroid reward ``(W,)``: progress of the drones' centroid towards the herd's.

    ``clip(gain * (previous - distance) / max_change, -1, 1)``, with ``max_change`` the largest change of
    the distance in one step (m): ``(drone top speed + cow top speed) * dt`` by default, the drone's top
    speed x dt with a gain of 5 in the authors' code.
    """
    d = np.asarray(distance, dtype=float)
    return _out(np.clip(gain * (np.asarray(previous, dtype=float) - d) / max_change, -1.0, 1.0))


def goal_progress(distance: np.ndarray, previous: np.ndarray, max_step: float) -> np.ndarray:
    """``(W,)`` the herd centroid's progress to the goal, ``(previous - distance) / max_step`` clipped to
    [-1, 1] (distances in m, ``max_step`` the most a calm herd walks in one step, m)."""
    return np.clip((np.asarray(previous) - np.asarray(distance)) / max_step, -1.0, 1.0)


def centring(distance: ArrayLike, scale: float) -> np.ndarray:
    """herdctl's centring term ``exp(-distance / scale)`` in (0, 1] (docs/facts.md section 7)."""
    return _out(np.exp(-np.asarray(distance, dtype=float) / scale))


def success_bonus(effectiveness: ArrayLike, tests_effectiveness: bool, p: TerminalBonusConfig) -> np.ndarray:
    """The authors' end-of-episode reward of a success ending ``(k,)`` (``_endOfEpisodeReward``):
    ``effectiveness_bonus x effectiveness`` (%) where the level's success test is on effectiveness, else a
    flat ``success_bonus``. (Their cattle-spacing level pays 50 only when every drone's two nearest drones
    are within tolerance; their formation levels pay 50 / N per such drone: herdctl pays the flat bonus.)

    :param effectiveness: ``(k,)`` % of cows enclosed at the success.
    :param tests_effectiveness: whether the level's success test includes an effectiveness threshold.
    """
    e = np.asarray(effectiveness, dtype=float)
    return _out(p.effectiveness_bonus * e if tests_effectiveness else np.full(e.shape, p.success_bonus))


def terminal_bonus(
    centroid_distance: ArrayLike, enclosed_fraction: ArrayLike, p: TerminalBonusConfig
) -> tuple[np.ndarray, np.ndarray]:
    """Section 4.1's terminal bonus of an episode that ended without failure, ``(centroid, herding)`` (on a
    success ending only, where ``p.on_time_limit`` is False).

    Centroid part: ``reached_bonus`` if the centroid distance is at most ``reach_distance``, else
    ``-distance_penalty * distance`` (paper: 1.5 x the distance). Herding part: ``herded_all_bonus`` when
    every cow is enclosed, ``herded_none_penalty`` when none is, ``fraction * herded_all_bonus`` between.

    :param centroid_distance: ``(k,)`` drone-centroid to herd-centroid distance, m.
    :param enclosed_fraction: ``(k,)`` fraction of cows inside the drones' polygon, in [0, 1].
    """
    d = np.asarray(centroid_distance, dtype=float)
    f = np.asarray(enclosed_fraction, dtype=float)
    centroid_part = np.where(d <= p.reach_distance, p.reached_bonus, -p.distance_penalty * d)
    herding_part = np.where(
        f >= 1.0, p.herded_all_bonus, np.where(f <= 0.0, p.herded_none_penalty, f * p.herded_all_bonus)
    )
    return _out(centroid_part), _out(herding_part)


# -- the ring preset (herdctl, docs/facts.md section 7) ----------------------------------------------------
def ring_radius(drone_xy: np.ndarray, cattle_xy: np.ndarray, herd_centroid: np.ndarray, standoff: float):
    """The ring's radius ``(W,)`` and each drone's distance from the herd's centroid ``(W, D)``, m.

    The ring's radius is the herd's radius, its farthest cow from its centroid, plus ``standoff``: the
    standoff is measured from the herd's edge, so the ring grows when the herd spreads.

    :param drone_xy: ``(W, D, 2)`` drone positions, m.
    :param cattle_xy: ``(W, n, 2)`` cow positions, m.
    :param herd_centroid: ``(W, 2)`` the herd's centroid, m.
    :param standoff: m beyond the herd's edge.
    """
    c = herd_centroid[:, None, :]
    cows = cattle_xy - c
    herd = np.sqrt((cows * cows).sum(-1).max(-1))
    drones = drone_xy - c
    return herd + standoff, np.sqrt((drones * drones).sum(-1))


def ring_spacing(radius: ArrayLike, active: ArrayLike) -> np.ndarray:
    """Desired spacing ``d* = 2 R sin(pi / N)``: the side of the regular N-gon on the ring of radius ``R``.

    For one drone (no neighbour) it is 0. For many drones it tends to ``2 pi R / N`` (docs/facts.md
    section 7).
    """
    n = np.maximum(np.asarray(active, dtype=float), 1.0)
    return _out(np.where(n >= 2, 2.0 * np.asarray(radius, dtype=float) * np.sin(np.pi / n), 0.0))


def ring_term(distance: np.ndarray, radius: np.ndarray, scale: float) -> np.ndarray:
    """``exp(-|r - R| / scale)`` ``(W, D)`` of each drone's distance ``r`` from the ring of radius ``R``."""
    return np.exp(-np.abs(distance - radius[:, None]) / scale)


def ring_spacing_term(
    distance: np.ndarray, valid: np.ndarray, d_star: np.ndarray, sigma: float, neighbours: int
) -> np.ndarray:
    """Mean over the ``neighbours`` nearest valid drones of ``exp(-((r - d*) / (sigma d*))^2 / 2)``.

    :param distance: ``(W, D, K)`` distances to the nearest other drones, nearest first, m.
    :param valid: ``(W, D, K)`` bool, which of those exist.
    :param d_star: ``(W,)`` desired spacing per world, m.
    :param sigma: width as a fraction of ``d*``.
    :param neighbours: how many nearest drones count.
    """
    r = np.where(valid[..., :neighbours], distance[..., :neighbours], 0.0)
    ok = valid[..., :neighbours]
    ds = d_star[:, None, None]
    z = (r - ds) / np.maximum(sigma * ds, 1e-9)
    value = np.exp(-0.5 * z * z) * ok
    return value.sum(-1) / np.maximum(ok.sum(-1), 1)


def proximity_term(nearest: np.ndarray, safety_distance: float) -> np.ndarray:
    """``-(max(0, 1 - r / safety))^2`` ``(W, D)`` of each drone's nearest-drone distance ``r``, m."""
    gap = np.maximum(1.0 - np.asarray(nearest, dtype=float) / safety_distance, 0.0)
    return -(gap * gap)
