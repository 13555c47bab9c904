"""How a drone's reward is formed each step from the paper's formulas (:mod:`herdctl.env.rewards`): the
terms, their weights, and :class:`RewardModel`, which computes them all from a step's geometry.

To change a term, edit its function in :mod:`herdctl.env.rewards` and its keys in ``conf/reward/`` (schema
:class:`herdctl.env.config.RewardConfig`). Nothing here keeps state: :meth:`RewardModel.compute` is a
function of its arguments, so a step's reward can be recomputed from the step's geometry.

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

from typing import NamedTuple

import numpy as np

from herdctl.env.config import RewardConfig
from herdctl.env.rewards import (
    centring,
    centroid_progress,
    drone_cattle_peak,
    drone_cattle_term,
    drone_drone_peak,
    drone_drone_term,
    goal_progress,
    proximity_term,
    ring_radius,
    ring_spacing,
    ring_spacing_term,
    ring_term,
    simple_spacing_term,
    team_mean,
)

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


class RewardTerms(NamedTuple):
    """Every reward term of one step, unweighted, ``(W, D)`` each (0 in padded slots), and the total."""

    terms: dict[str, np.ndarray]
    total: np.ndarray


class RewardModel:
    """A :class:`RewardConfig` with its normalisers computed once; :meth:`compute` is pure.

    :param config: the reward parameters and weights.
    :param max_centroid_change: ``(drone top speed + cow top speed) * dt``, m (normaliser of ``centroid``).
    :param max_drone_step: ``drone top speed * dt``, m: the normaliser instead where
        ``reward.centroid.include_cattle_speed`` is False (the authors' code).
    :param max_herd_step: ``cow top speed * dt``, m: the normaliser of ``goal_progress`` (task=drive).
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
        self._constants, self._flags = self._kernel_parameters()
        self._weight_vector = np.array([self.weights[name] for name in TERM_NAMES], dtype=float)
        self._sines = np.empty(0)  # sin(pi / n) per active drone count n, grown on first use

    def _kernel_parameters(self) -> tuple[np.ndarray, int]:
        """The constants (``reward_kernel.C_*``) and flag bits (``F_*``) of :mod:`herdctl.env.reward_kernel`'s
        loops, each constant computed as the NumPy code computes it (the same Python float)."""
        from herdctl.env import reward_kernel as rk
        from herdctl.env.rewards import _continuity

        cfg = self.config
        dd, dc, simple, ring = cfg.drone_drone, cfg.drone_cattle, cfg.drone_drone_simple, cfg.ring
        c = np.zeros(rk.N_CONSTANTS)
        c[rk.C_DD_D_STAR], c[rk.C_DD_SIGMA], c[rk.C_DD_P_COLL] = dd.d_star, dd.sigma, dd.p_coll
        c[rk.C_DD_R_COLL], c[rk.C_DD_R_L] = dd.r_coll, dd.r_l
        c[rk.C_DD_LONG_SCALE] = -1.0 / (dd.r_max - dd.r_l)
        c[rk.C_DD_LONG_GAIN], c[rk.C_DD_BONUS] = dd.long_range_gain, dd.distance_bonus
        c[rk.C_DD_PEAK] = 1.0 if self.drone_drone_peak is None else self.drone_drone_peak
        c[rk.C_DC_A], c[rk.C_DC_B], c[rk.C_DC_D] = dc.a, dc.b, dc.d
        c[rk.C_DC_NEAR_DIV] = 2.0 * dc.c * dc.c
        c[rk.C_DC_CLOSE_DIV] = 2.0 * dc.k * dc.k
        c[rk.C_DC_NEG_LAM], c[rk.C_DC_R0], c[rk.C_DC_CONT] = -dc.lam, dc.r0, _continuity(dc)
        c[rk.C_DC_PEAK] = 1.0 if self.drone_cattle_peak is None else self.drone_cattle_peak
        c[rk.C_CENTROID_GAIN], c[rk.C_CENTROID_MAX] = cfg.centroid.gain, self.max_centroid_change
        c[rk.C_CENTRING_SCALE] = cfg.centring.scale
        c[rk.C_RING_STANDOFF], c[rk.C_RING_SCALE] = ring.standoff, ring.radius_scale
        c[rk.C_RING_SIGMA], c[rk.C_RING_SAFETY] = ring.spacing_sigma, ring.safety_distance
        c[rk.C_SIMPLE_LOWER] = dd.d_star * (1.0 - simple.tolerance)
        c[rk.C_SIMPLE_UPPER] = dd.d_star * (1.0 + simple.tolerance)
        c[rk.C_SIMPLE_MAX_RANGE] = simple.max_range
        c[rk.C_GOAL_STEP] = np.nan if self.max_herd_step is None else self.max_herd_step
        bits = {
            rk.F_NORMALISE_DD: self.drone_drone_peak is not None,
            rk.F_NORMALISE_DC: self.drone_cattle_peak is not None,
            rk.F_SIMPLE: self.weights["drone_drone_simple"] != 0.0,
            rk.F_TEAM: cfg.team_average,
            rk.F_RING: self.uses_ring,
            rk.F_ALIVE: self.weights["alive"] != 0.0,
            rk.F_ENCLOSURE: self.needs_enclosure,
            rk.F_GOAL: self.uses_goal,
            rk.F_DD_BONUS: bool(dd.distance_bonus),
        }
        return c, sum(bit for bit, on in bits.items() if on)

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
        """All terms and the weighted total of one step (every term's formula: the module's docstring).

        Two compiled loops around one ``np.exp`` (:mod:`herdctl.env.reward_kernel`), the same bits as
        :meth:`compute_numpy`, which documents the arguments.
        """
        from herdctl.env import reward_kernel as rk

        if self.needs_enclosure and enclosed_fraction is None:
            raise ValueError("the enclosure term needs enclosed_fraction")
        if self.uses_ring and (drone_xy is None or cattle_xy is None or herd_centroid is None):
            raise ValueError("the ring terms need drone_xy, cattle_xy and herd_centroid")
        if self.uses_goal:
            if goal_distance is None or previous_goal_distance is None or goal_fraction is None:
                raise ValueError(
                    "the goal terms need task=drive: goal_distance, its previous value, goal_fraction"
                )
            if self.max_herd_step is None:
                raise ValueError("the goal_progress term needs max_herd_step")
        cfg = self.config
        # As the NumPy code's slices [..., :k], which keep at most the columns there are.
        columns = neighbour_distance.shape[-1]
        kd = min(cfg.drone_drone.neighbours, columns)
        kc = min(cfg.drone_cattle.nearest_cows, cow_distance.shape[-1])
        ks = min(cfg.ring.spacing_neighbours, columns) if self.uses_ring else 0
        worlds, slots = mask.shape
        if self.uses_ring and self._sines.size < slots:
            self._sines = rk.sin_table(slots)
        # Arrays the loops do not read (their term off or their input not given) as placeholders.
        none_w = centroid_distance
        none_wd = mask
        unused_xy = np.empty((worlds, 0, 2))
        args = rk.exponents(
            neighbour_distance,
            neighbour_valid,
            cow_distance,
            centroid_distance,
            mask,
            unused_xy if drone_xy is None else drone_xy,
            unused_xy if cattle_xy is None else cattle_xy,
            np.empty((worlds, 2)) if herd_centroid is None else herd_centroid,
            self._constants,
            self._flags,
            kd,
            kc,
            ks,
            self._sines,
        )
        given = (
            (time_limit is not None) * rk.G_TIME_LIMIT
            | (bonus_success is not None) * rk.G_SUCCESS
            | (shield_changed is not None) * rk.G_SHIELD_CHANGED
            | (shield_change is not None) * rk.G_SHIELD_CHANGE
        )
        out, total = rk.terms(
            np.exp(args),
            neighbour_distance,
            neighbour_valid,
            cow_distance,
            centroid_distance,
            previous_centroid_distance,
            bonus_centroid,
            bonus_herding,
            failed,
            failed if time_limit is None else time_limit,
            none_w if bonus_success is None else bonus_success,
            none_w if enclosed_fraction is None else np.asarray(enclosed_fraction, dtype=float).reshape(-1),
            none_wd if shield_changed is None else shield_changed,
            np.zeros(mask.shape) if shield_change is None else shield_change,
            none_w if goal_distance is None else np.asarray(goal_distance, dtype=float).reshape(-1),
            none_w if previous_goal_distance is None else previous_goal_distance,
            none_w if goal_fraction is None else np.asarray(goal_fraction, dtype=float).reshape(-1),
            mask,
            self._constants,
            self._flags,
            given,
            kd,
            kc,
            ks,
            self._weight_vector,
        )
        return RewardTerms(terms=dict(zip(TERM_NAMES, out, strict=True)), total=total)

    def compute_numpy(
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
        """:meth:`compute` in NumPy, term by term (:mod:`herdctl.env.rewards`' functions): the reference the
        compiled loops are tested against, bit for bit.

        :param mask: ``(W, D)`` bool, the drones that fly.
        :param neighbour_distance: ``(W, D, K)`` distances to the nearest other drones (at least
            ``drone_drone.neighbours`` of them), nearest first, m.
        :param neighbour_valid: ``(W, D, K)`` bool, which of those exist.
        :param cow_distance: ``(W, D, m)`` distances to the nearest cows (at least ``nearest_cows``), m.
        :param centroid_distance: ``(W,)`` this step's drone-centroid to herd-centroid distance, m.
        :param previous_centroid_distance: ``(W,)`` the same a step earlier, m.
        :param bonus_centroid: ``(W,)`` terminal bonus centroid part (0 where no bonus is due).
        :param bonus_herding: ``(W,)`` terminal bonus herding part (0 where no bonus is due).
        :param failed: ``(W,)`` bool, the episode ended in a failure this step.
        :param time_limit: ``(W,)`` bool, the episode ended by its time limit this step (default none).
        :param bonus_success: ``(W,)`` the authors' success bonus (0 where none is due; default none).
        :param drone_xy, cattle_xy, herd_centroid: ``(W, D, 2)``, ``(W, n, 2)``, ``(W, 2)`` positions, m;
            needed
            only when a ring term is weighted.
        :param enclosed_fraction: ``(W,)`` fraction of cows enclosed; needed only when ``enclosure`` is
            weighted.
        :param shield_changed: ``(W, D)`` bool, the drones whose command the shield changed (None: none).
        :param shield_change: ``(W, D)`` how far it moved them, as a fraction of the top speed (None: 0).
        :param goal_distance, previous_goal_distance: ``(W,)`` the herd centroid's distance to the goal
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
