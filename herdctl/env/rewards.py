"""Rewards: the paper's formulas as pure functions, and how a drone's reward is formed from them.

To change a term, edit its function here and its keys in ``conf/reward/`` (schema
:class:`herdctl.env.config.RewardConfig`). Nothing here keeps state: every function is a function of its
arguments, so a step's reward can be recomputed from the step's geometry.

How a drone's reward is formed each step (all terms are per drone, ``(W, D)``, and 0 in padded slots):

- ``centroid`` (paper section 3.3): the team's progress in bringing the drones' centroid to the herd's,
  ``gain * (previous distance - distance) / ((drone top speed + cow top speed) * dt)`` clipped to [-1, 1]
  (``reward.centroid``). The denominator is the fastest the distance can change in one step; the authors'
  code (``CattleAviary._computeReward``) takes the drone's top speed alone and a gain of 5. Every drone
  gets its team's value.
- ``drone_drone`` (eq. 4-7): the mean of :func:`drone_drone_spacing` over the drone's
  ``reward.drone_drone.neighbours`` nearest other active drones (fewer when fewer exist).
- ``drone_cattle`` (eq. 2-3): the mean of :func:`drone_cattle_spacing` over the drone's
  ``reward.drone_cattle.nearest_cows`` nearest cows (default 1: its standoff from the nearest cow).
- ``drone_drone_simple`` (the authors' code, not the paper): :func:`simple_spacing` over the same neighbours.
- With ``reward.team_average`` the three spacing terms are replaced by their mean over the world's flying
  drones, so every drone gets its team's value (the authors' code returns one reward for the whole team).
- ``centring`` (herdctl, docs/facts.md section 7, weight 0 in the paper preset): ``exp(-distance / scale)``
  of the
  centroid distance, the same for every drone.
- ``terminal_centroid`` and ``terminal_herding`` (section 4.1): the terminal bonus, only on the last step of
  an episode that ends without failure (time limit or success), the same for every drone.
- ``terminal_success`` (the authors' code, ``CattleAviary._endOfEpisodeReward``): on a success ending, a
  flat ``terminal.success_bonus`` or ``terminal.effectiveness_bonus`` x effectiveness (%) where the level
  tests effectiveness; weighted by ``terminal`` too.
- ``failure``: -1 on the last step of an episode ended by a failure (collision, isolation, centroid
  distance, altitude), the same for every drone.
- ``time_limit``: -1 on the last step of an episode ended by its time limit. The authors' code charges
  every truncation, failures and time limit alike, -50 (``failure`` and ``time_limit`` weights of 50).
- ``enclosure``: the fraction of cows inside the drones' polygon this step (the evaluation's score, dense;
  the authors' reward 4, ``effectiveness / 100``), the same for every drone, in [0, 1].
- ``alive``: 1 for every drone that flies, each step (the authors' "drone survival" is 0.1 x a weight).

The ring preset's terms (herdctl; weight 0 in the paper preset, and not computed then).
The paper's fixed spacing (0.8 m) and standoff from the nearest cow are collected as well by drones bunched
on one side of the herd as by a ring; these terms follow the herd's size instead:

- ``ring``: ``exp(-|r - R| / ring.radius_scale)``, ``r`` the drone's distance from the herd's centroid and
  ``R = herd radius + ring.standoff`` the ring's radius (:func:`ring_radius`), in (0, 1].
- ``ring_spacing``: the mean over the drone's ``ring.spacing_neighbours`` nearest drones of
  ``exp(-((r - d*) / (sigma d*))^2 / 2)``, ``d* = 2 R sin(pi / N)`` for ``N`` active drones
  (:func:`ring_spacing`), in [0, 1].
- ``alive`` (above) and ``enclosure`` (above) belong to the ring preset too. Without ``alive``, while the
  drones are still bunched at their spawn, the sum of the other terms is negative, and a policy learns to
  end episodes early (by losing the herd, or by colliding) rather than herd; with it, every failure
  forfeits the rest of an episode's reward.
- ``proximity``: ``-(1 - r / ring.safety_distance)^2`` of the drone's nearest drone below the safety
  distance, 0 beyond, in [-1, 0]: shaping against the collisions that end an episode.

The safety shield's terms (herdctl; weight 0 in every preset): training with the shield on
(``shield=drones`` or ``full``) and these weighted teaches the policy not to need it.

- ``shield_intervention``: -1 for each drone whose command the shield changed this step, else 0.
- ``shield_change``: ``-|change| / env.drone.max_speed``, how far the shield moved the drone's command, in
  [-1, 0] (:class:`herdctl.world.shield.ShieldReport`).

The drive task's terms (herdctl, issue 16; ``task=drive``, weighted in ``reward=drive`` only), the same
for every drone of a world:

- ``goal_progress``: the step's progress of the herd's centroid towards the goal paddock's centre,
  ``(previous distance - distance) / (cow top speed x dt)`` clipped to [-1, 1]: 1 when the herd walks
  straight at the goal at its calm top speed (:func:`goal_progress`).
- ``goal_fraction``: the share of the herd inside the paddock this step, in [0, 1]
  (:func:`herdctl.metrics.goal_fraction`).

Normalisation (section 3.3, "normalised to [-1, 1]"): the two spacing terms are divided by their peak
value over ``r >= 0`` (so that the ideal spacing scores exactly +1) and clipped to [-1, 1]
(``reward.normalise``; the authors' code uses their raw values); the centroid term is normalised by
construction; the terminal bonus and failure are not normalised. Then
``total = sum_k weight_k * term_k`` with the weights of ``reward.weights`` (paper: centroid 1.0,
drone-drone 0.8, drone-cattle 0.6), the weight ``terminal`` applying to both terminal parts.
"""

from __future__ import annotations

import dataclasses
from typing import NamedTuple, TypeVar

import numpy as np

from herdctl.env.config import (
    DroneCattleSpacingConfig,
    DroneDroneSpacingConfig,
    RewardConfig,
    SimpleSpacingConfig,
    TerminalBonusConfig,
    paper_reward,
)

# A parameter dataclass of one reward term.
P = TypeVar("P", DroneCattleSpacingConfig, DroneDroneSpacingConfig, SimpleSpacingConfig)

ArrayLike = np.ndarray | float

# Names of the terms, in the order they are reported.
TERM_NAMES: tuple[str, ...] = (
    "centroid",
    "drone_drone",
    "drone_cattle",
    "centring",
    "terminal_centroid",
    "terminal_herding",
    "failure",
    "ring",
    "ring_spacing",
    "enclosure",
    "proximity",
    "alive",
    "time_limit",
    "drone_drone_simple",
    "terminal_success",
    "shield_intervention",
    "shield_change",
    "goal_progress",
    "goal_fraction",
)
# The drive task's terms (task=drive), computed only when weighted.
GOAL_TERMS: tuple[str, ...] = ("goal_progress", "goal_fraction")
# The ring preset's own terms, computed only when weighted.
RING_TERMS: tuple[str, ...] = ("ring", "ring_spacing", "proximity")
# The weight (a key of reward.weights) that multiplies each term.
TERM_WEIGHT: dict[str, str] = {
    "centroid": "centroid",
    "drone_drone": "drone_drone",
    "drone_cattle": "drone_cattle",
    "centring": "centring",
    "terminal_centroid": "terminal",
    "terminal_herding": "terminal",
    "failure": "failure",
    "ring": "ring",
    "ring_spacing": "ring_spacing",
    "enclosure": "enclosure",
    "proximity": "proximity",
    "alive": "alive",
    "time_limit": "time_limit",
    "drone_drone_simple": "drone_drone_simple",
    "terminal_success": "terminal",
    "shield_intervention": "shield_intervention",
    "shield_change": "shield_change",
    "goal_progress": "goal_progress",
    "goal_fraction": "goal_fraction",
}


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

    Args:
        r: distances, any shape, m.

    Returns:
        ``f(r)``, the shape of ``r`` (unnormalised).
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

    Args:
        r: distances, any shape, m.

    Returns:
        ``R(r)``, the shape of ``r`` (unnormalised).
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

    Args:
        distance: ``(W, D, K)`` distances to the ``K`` nearest other drones, nearest first, m.
        valid: ``(W, D, K)`` bool, False where fewer than ``K`` other drones fly (those entries are ignored).
        p: the eq. (4)-(7) parameters.
        peak: :func:`drone_drone_peak` of ``p`` (None: raw values).
    """
    r = np.where(valid, distance, 0.0)
    value = normalise(_drone_drone(r, p), peak) * valid
    return value.sum(-1) / np.maximum(valid.sum(-1), 1)


def simple_spacing_term(
    distance: np.ndarray, valid: np.ndarray, d_star: float, p: SimpleSpacingConfig
) -> np.ndarray:
    """The authors' simple spacing term ``(W, D)``: mean of :func:`simple_spacing` over the valid neighbours.

    Args:
        distance: ``(W, D, K)`` distances to the ``K`` nearest other drones, nearest first, m.
        valid: ``(W, D, K)`` bool, which of those exist.
        d_star: desired distance, m.
        p: tolerance and range.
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

    Args:
        distance: ``(W, D, m)`` distances to the ``m = nearest_cows`` nearest cows, m.
        p: the eq. (2)-(3) parameters.
        peak: :func:`drone_cattle_peak` of ``p`` (None: raw values).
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

    Args:
        effectiveness: ``(k,)`` % of cows enclosed at the success.
        tests_effectiveness: whether the level's success test includes an effectiveness threshold.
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

    Args:
        centroid_distance: ``(k,)`` drone-centroid to herd-centroid distance, m.
        enclosed_fraction: ``(k,)`` fraction of cows inside the drones' polygon, in [0, 1].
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

    Args:
        drone_xy: ``(W, D, 2)`` drone positions, m.
        cattle_xy: ``(W, n, 2)`` cow positions, m.
        herd_centroid: ``(W, 2)`` the herd's centroid, m.
        standoff: m beyond the herd's edge.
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

    Args:
        distance: ``(W, D, K)`` distances to the nearest other drones, nearest first, m.
        valid: ``(W, D, K)`` bool, which of those exist.
        d_star: ``(W,)`` desired spacing per world, m.
        sigma: width as a fraction of ``d*``.
        neighbours: how many nearest drones count.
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


class RewardTerms(NamedTuple):
    """Every reward term of one step, unweighted, ``(W, D)`` each (0 in padded slots), and the total."""

    terms: dict[str, np.ndarray]
    total: np.ndarray


class RewardModel:
    """A :class:`RewardConfig` with its normalisers computed once; :meth:`compute` is pure.

    Args:
        config: the reward parameters and weights.
        max_centroid_change: ``(drone top speed + cow top speed) * dt``, m (normaliser of ``centroid``).
        max_drone_step: ``drone top speed * dt``, m: the normaliser instead where
            ``reward.centroid.include_cattle_speed`` is False (the authors' code).
        max_herd_step: ``cow top speed * dt``, m: the normaliser of ``goal_progress`` (task=drive).
    """

    def __init__(
        self,
        config: RewardConfig,
        max_centroid_change: float,
        max_drone_step: float | None = None,
        max_herd_step: float | None = None,
    ) -> None:
        self.config = config
        self.max_herd_step = max_herd_step
        if config.centroid.include_cattle_speed:
            self.max_centroid_change = max_centroid_change
        elif max_drone_step is None:
            raise ValueError("reward.centroid.include_cattle_speed=false needs max_drone_step")
        else:
            self.max_centroid_change = max_drone_step
        self.drone_drone_peak = drone_drone_peak(config.drone_drone) if config.normalise else None
        self.drone_cattle_peak = drone_cattle_peak(config.drone_cattle) if config.normalise else None
        weights = config.weights.as_dict()
        self.weights = {name: weights[TERM_WEIGHT[name]] for name in TERM_NAMES}
        self.uses_ring = any(self.weights[name] != 0.0 for name in RING_TERMS)
        self.uses_goal = any(self.weights[name] != 0.0 for name in GOAL_TERMS)

    @property
    def needs_enclosure(self) -> bool:
        """Whether :meth:`compute` needs the step's enclosed fraction (a winding-number test per world)."""
        return self.weights["enclosure"] != 0.0

    def desired_spacing(self, drone_xy: np.ndarray, cattle_xy: np.ndarray, mask: np.ndarray) -> np.ndarray:
        """The desired drone spacing ``(k,)`` of each world, m: the ring's ``d*`` when the ring preset's
        spacing is weighted, else ``drone_drone.d_star`` (what a formation level's success is judged on)."""
        k = len(mask)
        if self.weights["ring_spacing"] == 0.0:
            return np.full(k, self.config.drone_drone.d_star)
        herd = cattle_xy.mean(1)
        radius, _ = ring_radius(drone_xy, cattle_xy, herd, self.config.ring.standoff)
        return np.asarray(ring_spacing(radius, mask.sum(1)), dtype=float).reshape(k)

    def compute(
        self,
        *,
        mask: np.ndarray,
        neighbour_distance: np.ndarray,
        neighbour_valid: np.ndarray,
        cow_distance: np.ndarray,
        centroid_distance: np.ndarray,
        previous_centroid_distance: np.ndarray,
        bonus_centroid: np.ndarray,
        bonus_herding: np.ndarray,
        failed: np.ndarray,
        time_limit: np.ndarray | None = None,
        bonus_success: np.ndarray | None = None,
        drone_xy: np.ndarray | None = None,
        cattle_xy: np.ndarray | None = None,
        herd_centroid: np.ndarray | None = None,
        enclosed_fraction: np.ndarray | None = None,
        shield_changed: np.ndarray | None = None,
        shield_change: np.ndarray | None = None,
        goal_distance: np.ndarray | None = None,
        previous_goal_distance: np.ndarray | None = None,
        goal_fraction: np.ndarray | None = None,
    ) -> RewardTerms:
        """All terms and the weighted total of one step.

        Args:
            mask: ``(W, D)`` bool, the drones that fly.
            neighbour_distance: ``(W, D, K)`` distances to the nearest other drones (at least
                ``drone_drone.neighbours`` of them), nearest first, m.
            neighbour_valid: ``(W, D, K)`` bool, which of those exist.
            cow_distance: ``(W, D, m)`` distances to the nearest cows (at least ``nearest_cows``), m.
            centroid_distance: ``(W,)`` this step's drone-centroid to herd-centroid distance, m.
            previous_centroid_distance: ``(W,)`` the same a step earlier, m.
            bonus_centroid: ``(W,)`` terminal bonus centroid part (0 where no bonus is due).
            bonus_herding: ``(W,)`` terminal bonus herding part (0 where no bonus is due).
            failed: ``(W,)`` bool, the episode ended in a failure this step.
            time_limit: ``(W,)`` bool, the episode ended by its time limit this step (default none).
            bonus_success: ``(W,)`` the authors' success bonus (0 where none is due; default none).
            drone_xy, cattle_xy, herd_centroid: ``(W, D, 2)``, ``(W, n, 2)``, ``(W, 2)`` positions, m; needed
                only when a ring term is weighted.
            enclosed_fraction: ``(W,)`` fraction of cows enclosed; needed only when ``enclosure`` is weighted.
            shield_changed: ``(W, D)`` bool, the drones whose command the shield changed (None: none).
            shield_change: ``(W, D)`` how far it moved them, as a fraction of the top speed (None: 0).
            goal_distance, previous_goal_distance: ``(W,)`` the herd centroid's distance to the goal
                paddock's centre this step and a step earlier, m; goal_fraction: ``(W,)`` the share of the
                herd inside it; needed only when a goal term is weighted (task=drive).
        """
        cfg = self.config
        kd = cfg.drone_drone.neighbours
        kc = cfg.drone_cattle.nearest_cows
        zero_world = np.zeros(len(mask))
        world = {
            "centroid": centroid_progress(
                centroid_distance, previous_centroid_distance, self.max_centroid_change, cfg.centroid.gain
            ),
            "centring": centring(centroid_distance, cfg.centring.scale),
            "terminal_centroid": bonus_centroid,
            "terminal_herding": bonus_herding,
            "terminal_success": zero_world if bonus_success is None else bonus_success,
            "failure": -np.asarray(failed, dtype=float),
            "time_limit": zero_world if time_limit is None else -np.asarray(time_limit, dtype=float),
        }
        maskf = mask.astype(float)
        terms = {
            "centroid": world["centroid"][:, None] * maskf,
            "drone_drone": drone_drone_term(
                neighbour_distance[..., :kd],
                neighbour_valid[..., :kd],
                cfg.drone_drone,
                self.drone_drone_peak,
            )
            * maskf,
            "drone_cattle": drone_cattle_term(
                cow_distance[..., :kc], cfg.drone_cattle, self.drone_cattle_peak
            )
            * maskf,
        }
        zeros = np.zeros_like(maskf)
        terms["drone_drone_simple"] = zeros
        if self.weights["drone_drone_simple"] != 0.0:
            terms["drone_drone_simple"] = (
                simple_spacing_term(
                    neighbour_distance[..., :kd],
                    neighbour_valid[..., :kd],
                    cfg.drone_drone.d_star,
                    cfg.drone_drone_simple,
                )
                * maskf
            )
        if cfg.team_average:
            for name in ("drone_drone", "drone_cattle", "drone_drone_simple"):
                terms[name] = team_mean(terms[name], maskf)
        for name in (
            "centring",
            "terminal_centroid",
            "terminal_herding",
            "terminal_success",
            "failure",
            "time_limit",
        ):
            terms[name] = np.asarray(world[name], dtype=float).reshape(-1)[:, None] * maskf
        for name in (*RING_TERMS, "enclosure"):
            terms[name] = zeros
        terms["alive"] = maskf if self.weights["alive"] != 0.0 else zeros
        if self.needs_enclosure:
            if enclosed_fraction is None:
                raise ValueError("the enclosure term needs enclosed_fraction")
            terms["enclosure"] = np.asarray(enclosed_fraction, dtype=float).reshape(-1)[:, None] * maskf
        if self.uses_ring:
            terms.update(
                self._ring_terms(
                    maskf,
                    neighbour_distance,
                    neighbour_valid,
                    drone_xy,
                    cattle_xy,
                    herd_centroid,
                )
            )
        terms["shield_intervention"] = zeros if shield_changed is None else -(shield_changed * maskf)
        terms["shield_change"] = zeros if shield_change is None else -np.minimum(shield_change, 1.0) * maskf
        for name in GOAL_TERMS:
            terms[name] = zeros
        if self.uses_goal:
            if goal_distance is None or previous_goal_distance is None or goal_fraction is None:
                raise ValueError(
                    "the goal terms need task=drive: goal_distance, its previous value, goal_fraction"
                )
            if self.max_herd_step is None:
                raise ValueError("the goal_progress term needs max_herd_step")
            progress = goal_progress(goal_distance, previous_goal_distance, self.max_herd_step)
            terms["goal_progress"] = progress.reshape(-1)[:, None] * maskf
            terms["goal_fraction"] = np.asarray(goal_fraction, dtype=float).reshape(-1)[:, None] * maskf
        terms = {name: terms[name] for name in TERM_NAMES}
        weighted = (self.weights[name] * terms[name] for name in TERM_NAMES if self.weights[name] != 0.0)
        return RewardTerms(terms=terms, total=sum(weighted, np.zeros_like(maskf)))

    def _ring_terms(
        self,
        maskf: np.ndarray,
        neighbour_distance: np.ndarray,
        neighbour_valid: np.ndarray,
        drone_xy: np.ndarray | None,
        cattle_xy: np.ndarray | None,
        herd_centroid: np.ndarray | None,
    ) -> dict[str, np.ndarray]:
        """The ring preset's own terms ``(W, D)`` (0 in padded slots)."""
        if drone_xy is None or cattle_xy is None or herd_centroid is None:
            raise ValueError("the ring terms need drone_xy, cattle_xy and herd_centroid")
        ring = self.config.ring
        radius, distance = ring_radius(drone_xy, cattle_xy, herd_centroid, ring.standoff)
        terms = {
            "ring": ring_term(distance, radius, ring.radius_scale) * maskf,
            "ring_spacing": ring_spacing_term(
                neighbour_distance,
                neighbour_valid,
                np.asarray(ring_spacing(radius, maskf.sum(1)), dtype=float).reshape(-1),
                ring.spacing_sigma,
                ring.spacing_neighbours,
            )
            * maskf,
            "proximity": proximity_term(neighbour_distance[..., 0], ring.safety_distance)
            * maskf,  # inf: none
        }
        return terms
