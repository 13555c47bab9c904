"""Cattle: Olfati-Saber alpha-lattice flocking, batched over worlds (paper eq. 1; Olfati-Saber 2006).

Every array carries the world dimension first: positions and velocities are ``(W, n, 2)`` in metres and
metres per second. Cow-cow terms are evaluated only over the pairs inside the interaction range: found by
testing every pair up to ``dense_max_cows`` cows a world, through a grid of cells beyond, so that a 200-cow
herd costs work in proportion to its neighbours, not to ``n^2``; both in compiled loops
(:mod:`herdctl.world.step_kernel`) that give the same pairs in the same order, so the same bits.

:class:`FlockingModel` is the deterministic law: the alpha lattice, the group objective (gamma agent) and
the drones' push. :class:`Herd` adds what the presets of ``conf/env/cattle/`` need on top, as per-world
state: a consensus point that drifts, grazing noise, a top speed that rises near drones (panic) and cows
that react late (laggards). Every random number a world uses is a pure function of its scenario's seed
(:func:`herdctl.world.scenario.cattle_stream`), its step count since reset and the cow's index
(:func:`counter_normals`, a counter-based generator): a world plays the same herd however the worlds are
batched or sharded, and every controller of an evaluation meets the same herd.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from herdctl.config.cattle import CattleConfig

if TYPE_CHECKING:
    from types import ModuleType

FloatArray = np.ndarray

# SplitMix64 (Steele, Lea, Flood 2014, "Fast splittable pseudorandom number generators"): the golden-ratio
# increment and the two multipliers of its output function (Stafford's Mix13 variant). Its n-th output is
# mix(seed + n * gamma), so any position of a sequence can be computed directly.
_GAMMA = 0x9E3779B97F4A7C15
_MIX_1 = 0xBF58476D1CE4E5B9
_MIX_2 = 0x94D049BB133111EB
_STREAMS = 4  # noise streams per step: 0 grazing, 1 consensus-point heading (2, 3 spare)
_U53 = 2.0**-53
# The grid's cells are this much wider than the interaction range, so that two cows in range never lie two
# cells apart whatever the rounding of their cell indices.
_CELL_MARGIN = 1.0 + 1e-9


def _mix64(z: np.ndarray) -> np.ndarray:
    """SplitMix64's output function on ``uint64`` arrays (wrapping arithmetic)."""
    z = (z ^ (z >> np.uint64(30))) * np.uint64(_MIX_1)
    z = (z ^ (z >> np.uint64(27))) * np.uint64(_MIX_2)
    return z ^ (z >> np.uint64(31))


def counter_normals(keys: np.ndarray, steps: np.ndarray, stream: int, count: int) -> FloatArray:
    """Standard normal pairs ``(W, count, 2)``, a pure function of each world's ``(key, step)``.

    Element ``(w, j)`` takes the two SplitMix64 outputs at positions ``((steps[w] * 4 + stream) * 2**32 +
    2 j + {1, 2})`` of world ``w``'s sequence (seeded with ``keys[w]``) as two uniforms in (0, 1), which
    the Box-Muller transform turns into two independent standard normals. No generator state is kept, so
    a world's noise does not depend on which other worlds are stepped with it.

    :param keys: ``(W,)`` uint64, one key per world (drawn at reset from its scenario).
    :param steps: ``(W,)`` int, the world's step count since reset.
    :param stream: which of the per-step streams (``0 <= stream < 4``).
    :param count: pairs per world (``< 2**31``).
    """
    block = (np.asarray(steps).astype(np.uint64) * np.uint64(_STREAMS) + np.uint64(stream)) << np.uint64(32)
    start = np.asarray(keys, dtype=np.uint64) + block * np.uint64(_GAMMA)  # (W,)
    offsets = np.arange(1, 2 * count + 1, dtype=np.uint64) * np.uint64(_GAMMA)
    bits = _mix64(start[:, None] + offsets[None, :])  # (W, 2 count)
    uniform = ((bits >> np.uint64(11)).astype(np.float64) + 0.5) * _U53  # (0, 1), never 0
    radius = np.sqrt(-2.0 * np.log(uniform[:, 0::2]))
    angle = (2.0 * np.pi) * uniform[:, 1::2]
    out = np.empty((len(start), count, 2))
    out[..., 0] = radius * np.cos(angle)
    out[..., 1] = radius * np.sin(angle)
    return out


def _kernel() -> ModuleType:
    """:mod:`herdctl.world.step_kernel`, imported on first use (importing numba takes about 0.8 s, which a
    command that never steps a herd should not pay)."""
    from herdctl.world import step_kernel

    return step_kernel


def sigma_norm(squared_norm: FloatArray | float, eps: float) -> FloatArray | float:
    """Olfati-Saber's sigma-norm ``(sqrt(1 + eps ||z||^2) - 1) / eps``, from the squared norm."""
    return (np.sqrt(1.0 + eps * squared_norm) - 1.0) / eps


def bump(x: FloatArray, h: float) -> FloatArray:
    """The bump function rho_h: 1 on [0, h), a cosine fall to 0 on [h, 1], 0 beyond."""
    inner = 0.5 * (1.0 + np.cos(np.pi * (np.clip(x, h, 1.0) - h) / (1.0 - h)))
    return np.where(x < h, 1.0, inner)


@dataclass(frozen=True)
class FlockingModel:
    """The flocking law with its derived constants computed once from a :class:`CattleConfig`."""

    config: CattleConfig
    r_alpha: float  # sigma-norm of the interaction range
    d_alpha: float  # sigma-norm of the lattice distance
    phi_c: float  # c = |a - b| / sqrt(4ab)

    @classmethod
    def from_config(cls, config: CattleConfig) -> FlockingModel:
        eps = config.sigma_epsilon
        return cls(
            config=config,
            r_alpha=float(sigma_norm(config.interaction_range**2, eps)),
            d_alpha=float(sigma_norm(config.lattice_distance**2, eps)),
            phi_c=abs(config.phi_a - config.phi_b) / math.sqrt(4.0 * config.phi_a * config.phi_b),
        )

    @property
    def _lattice_constants(self) -> tuple[float, ...]:
        """The constants of :func:`herdctl.world.step_kernel.lattice_pairs`, in its order."""
        cfg = self.config
        return (
            cfg.sigma_epsilon,
            self.r_alpha,
            cfg.bump_h,
            self.d_alpha,
            self.phi_c,
            cfg.phi_a + cfg.phi_b,
            cfg.phi_a - cfg.phi_b,
            cfg.gradient_gain,
            cfg.consensus_gain,
        )

    # -- pairwise functions of the squared distance ---------------------------------------------------
    def pair_weights(self, d2: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Gradient and consensus weights of cow pairs from their squared distances.

        Returns ``(w, a)`` where the gradient term of paper eq. (1) is ``sum_j w_ij (q_j - q_i)``
        (``w = phi_alpha(||q_ij||_s) / sqrt(1 + eps ||q_ij||^2)``, the sigma-norm gradient's denominator
        folded in) and the consensus term is ``sum_j a_ij (p_j - p_i)``.
        """
        cfg = self.config
        eps = cfg.sigma_epsilon
        root = np.sqrt(1.0 + eps * d2)
        z = (root - 1.0) / eps
        a = bump(z / self.r_alpha, cfg.bump_h)
        s = z - self.d_alpha + self.phi_c
        phi = 0.5 * ((cfg.phi_a + cfg.phi_b) * s / np.sqrt(1.0 + s * s) + (cfg.phi_a - cfg.phi_b))
        return a * phi / root, a

    def potential(self, d2: FloatArray, grid: int = 2001) -> FloatArray:
        """Pair potential psi_alpha(||q_ij||_s) = integral of phi_alpha from d_alpha (for energy checks)."""
        z_max = float(self.r_alpha)
        zs = np.linspace(0.0, z_max, grid)
        cfg = self.config
        s = zs - self.d_alpha + self.phi_c
        phi = 0.5 * ((cfg.phi_a + cfg.phi_b) * s / np.sqrt(1.0 + s * s) + (cfg.phi_a - cfg.phi_b))
        phi_alpha = bump(zs / self.r_alpha, cfg.bump_h) * phi
        cumulative = np.concatenate([[0.0], np.cumsum(0.5 * (phi_alpha[1:] + phi_alpha[:-1]) * np.diff(zs))])
        cumulative -= np.interp(self.d_alpha, zs, cumulative)
        z = sigma_norm(np.asarray(d2), cfg.sigma_epsilon)
        return np.interp(np.minimum(z, z_max), zs, cumulative)

    # -- the control law --------------------------------------------------------------------------------
    def acceleration(
        self,
        pos: FloatArray,
        vel: FloatArray,
        drone_pos: FloatArray | None = None,
        drone_mask: np.ndarray | None = None,
    ) -> FloatArray:
        """Acceleration of every cow, ``(W, n, 2)``, under the deterministic law: the alpha lattice, the group
        objective towards its configured target taken in the world frame (no drift: :class:`Herd` keeps the
        per-world, drifting consensus points) and the drones' push, times ``acceleration_scale``.

        :param pos: cow positions ``(W, n, 2)``, m.
        :param vel: cow velocities ``(W, n, 2)``, m/s.
        :param drone_pos: drone positions ``(W, D, 2)``, m, or None for no drones.
        :param drone_mask: ``(W, D)`` bool, True for drones that fly this episode.
        """
        cfg = self.config
        acc = self.alpha_term(pos, vel)
        if cfg.group_objective.enabled:
            go = cfg.group_objective
            offset = pos - np.asarray(go.target, dtype=pos.dtype)
            acc -= go.position_gain * offset / np.sqrt(1.0 + (offset * offset).sum(-1, keepdims=True))
            acc -= go.velocity_gain * vel
        if drone_pos is not None and drone_pos.shape[1] > 0:
            acc += self.drone_repulsion(pos, drone_pos, drone_mask)
        if cfg.acceleration_scale != 1.0:
            acc *= cfg.acceleration_scale
        return acc

    def neighbour_pairs(self, pos: FloatArray) -> tuple[np.ndarray, np.ndarray]:
        """Pairs ``(i, j)`` of cows closer than the interaction range, as flat indices into
        ``pos.reshape(-1, 2)``: each unordered pair once, ``i < j``, never across worlds.

        Ordered by world, then ``i``, then ``j``, the order the lattice's sums follow. Small herds test
        every pair (:func:`herdctl.world.step_kernel.near_pairs`); past ``dense_max_cows`` a grid of cells
        a little wider than the range finds the same pairs (:func:`herdctl.world.step_kernel.grid_pairs`),
        so the cost follows the number of neighbours.
        """
        r = self.config.interaction_range
        pos = np.ascontiguousarray(pos, dtype=float)
        if pos.shape[1] <= self.config.dense_max_cows:
            return _kernel().near_pairs(pos, r * r)
        return _kernel().grid_pairs(pos, r * r, r * _CELL_MARGIN)

    def alpha_term(self, pos: FloatArray, vel: FloatArray) -> FloatArray:
        """Paper eq. (1), (W, n, 2): c1a sum_j phi_alpha(||q_ij||_s) n_ij + c2a sum_j a_ij (p_j - p_i)."""
        pos = np.ascontiguousarray(pos, dtype=float)
        i, j = self.neighbour_pairs(pos)
        acc = np.empty(pos.shape)
        # Per pair, pair_weights and c1a w q_ij + c2a a p_ij; antisymmetric in (i, j), so cow j receives the
        # negation of what cow i receives. Two cows exactly on top of each other have no direction to repel
        # along: -x for the lower index, +x for the higher, so that they separate deterministically.
        _kernel().lattice_pairs(
            pos.reshape(-1, 2),
            np.ascontiguousarray(vel, dtype=float).reshape(-1, 2),
            np.ascontiguousarray(i, dtype=np.int64),
            np.ascontiguousarray(j, dtype=np.int64),
            tuple(map(float, self._lattice_constants)),
            acc.reshape(-1, 2),
        )
        return acc

    def drone_repulsion(
        self, pos: FloatArray, drone_pos: FloatArray, drone_mask: np.ndarray | None
    ) -> FloatArray:
        """Push of the drones on every cow, ``(W, n, 2)``: an inverse-distance law (or inverse-square,
        ``drone_repulsion_power = 2``, as the authors' ``_predator_avoidance_term``) inside the repulsion
        radius, softened so that it stays finite when a drone sits exactly on a cow."""
        return self.drone_push(pos, drone_pos, drone_mask)[0]

    def drone_push(
        self,
        pos: FloatArray,
        drone_pos: FloatArray,
        drone_mask: np.ndarray | None,
        nearest: bool = False,
    ) -> tuple[FloatArray, FloatArray | None, FloatArray | None]:
        """The drones' push ``(W, n, 2)`` (see :meth:`drone_repulsion`) and, with ``nearest``, each cow's
        distance to its nearest flying drone ``(W, n)`` in m (inf without one) and the unit vector from that
        drone to the cow ``(W, n, 2)`` (0 without one), from one distance pass.

        ``push = gain (1 / (d + s)^p - 1 / (R + s)^p)`` along the unit vector away from the drone for
        ``d < R``, 0 beyond (``R`` the radius, ``s`` the softening, ``p`` the power).
        """
        cfg = self.config
        soft = cfg.drone_repulsion_softening
        power = cfg.drone_repulsion_power
        if power == 1.0:  # the compiled loop (the same bits), sums over drones by NumPy as below
            return self._inverse_distance_push(pos, drone_pos, drone_mask, nearest)
        dx = pos[:, :, None, 0] - drone_pos[:, None, :, 0]  # (W, n, D): cow - drone
        dy = pos[:, :, None, 1] - drone_pos[:, None, :, 1]
        dist = np.sqrt(dx * dx + dy * dy)
        # Positive exactly inside the radius, so clipping at 0 applies the cutoff.
        if power == 1.0:
            magnitude = cfg.drone_repulsion_gain * (
                1.0 / (dist + soft) - 1.0 / (cfg.drone_repulsion_radius + soft)
            )
        else:
            magnitude = cfg.drone_repulsion_gain * (
                (dist + soft) ** -power - (cfg.drone_repulsion_radius + soft) ** -power
            )
        np.maximum(magnitude, 0.0, out=magnitude)
        if drone_mask is not None:
            magnitude *= drone_mask[:, None, :]
        closest = away = None
        if nearest:
            flying = dist if drone_mask is None else np.where(drone_mask[:, None, :], dist, np.inf)
            which = flying.argmin(-1)[..., None]  # (W, n, 1)
            closest = np.take_along_axis(flying, which, -1)[..., 0]
            scale = np.where(np.isfinite(closest), 1.0 / np.maximum(closest, 1e-12), 0.0)
            away = np.stack(
                [np.take_along_axis(dx, which, -1)[..., 0], np.take_along_axis(dy, which, -1)[..., 0]], -1
            )
            away *= scale[..., None]
        # Along the unit vector away from the drone; at distance 0, dx = dy = 0 and the push is 0.
        magnitude /= np.maximum(dist, 1e-12)
        out = np.empty(pos.shape)
        out[..., 0] = (magnitude * dx).sum(-1)
        out[..., 1] = (magnitude * dy).sum(-1)
        return out, closest, away

    def _inverse_distance_push(
        self, pos: FloatArray, drone_pos: FloatArray, drone_mask: np.ndarray | None, nearest: bool
    ) -> tuple[FloatArray, FloatArray | None, FloatArray | None]:
        """:meth:`drone_push` for ``drone_repulsion_power = 1`` by
        :func:`herdctl.world.step_kernel.drone_push_terms`: the per-drone terms compiled, their sums over
        the drones NumPy's, as in :meth:`drone_push`."""
        cfg = self.config
        worlds, n, _ = pos.shape
        slots = drone_pos.shape[1]
        mask = np.ones((worlds, slots), dtype=bool) if drone_mask is None else drone_mask
        px = np.empty((worlds, n, slots))
        py = np.empty((worlds, n, slots))
        closest = np.empty((worlds, n)) if nearest else np.empty((0, 0))
        away = np.empty((worlds, n, 2)) if nearest else np.empty((0, 0, 0))
        _kernel().drone_push_terms(
            np.ascontiguousarray(pos, dtype=float),
            np.ascontiguousarray(drone_pos, dtype=float),
            np.ascontiguousarray(mask, dtype=bool),
            float(cfg.drone_repulsion_gain),
            float(cfg.drone_repulsion_softening),
            1.0 / (cfg.drone_repulsion_radius + cfg.drone_repulsion_softening),
            nearest,
            px,
            py,
            closest,
            away,
        )
        out = np.empty(pos.shape)
        out[..., 0] = px.sum(-1)
        out[..., 1] = py.sum(-1)
        return out, (closest if nearest else None), (away if nearest else None)


def integrate(
    pos: FloatArray, vel: FloatArray, acc: FloatArray, dt: float, max_speed: float | FloatArray
) -> tuple[FloatArray, FloatArray]:
    """Semi-implicit Euler step with the speed capped at ``max_speed`` (m/s, or ``(W, n, 1)`` per cow);
    returns new ``(pos, vel)``."""
    vel = vel + acc * dt
    speed = np.sqrt((vel * vel).sum(-1, keepdims=True))
    vel = vel * np.minimum(1.0, max_speed / np.maximum(speed, 1e-12))
    return pos + vel * dt, vel


class Herd:
    """The per-world state of the herd's optional terms, and the step that applies them.

    The world keeps the cows' positions and velocities; :meth:`step` maps them to the next ones under
    :class:`FlockingModel` plus, as the config enables them:

    - **group objective** (the authors' ``_global_clustering``): ``-c1g sigma_1(q_i - c_w) - c2g p_i``
      towards the consensus point ``c_w`` of world ``w``, which starts at the target (world frame, or from
      the herd's spawn centre) and drifts at ``drift_speed`` along a heading drawn per scenario, turning as a
      random walk (``drift_turn_sd`` rad per sqrt(s));
    - **laggards**: ``round(fraction n)`` cows per world, drawn per scenario, feel the drones' push
      ``delay`` seconds late (a dead time: the push of ``round(delay / dt)`` steps ago) and through a
      first-order lag of time constant ``reaction_time``;
    - **grazing**: a Langevin term ``-p_i / tau + speed_sd sqrt(2 / tau) xi_i / sqrt(dt)`` with ``xi``
      standard normal per cow, axis and step (Euler-Maruyama);
    - **panic**: a flight response. With ``d`` the distance to the nearest flying drone and
      ``s(d) = 1 / (1 + exp((d - radius) / sharpness))`` how deep it is in the cow's flight zone, the cow's
      top speed rises to ``v_f(d) = max_speed + (flight_speed - max_speed) s(d)`` and it is driven towards
      fleeing at that speed straight away from the drone, ``s(d) (v_f(d) e_away - p_i) / response_time``,
      whatever its neighbours do (Grandin: deep inside the flight zone cattle bolt rather than move off
      calmly). The flight zone is the drones' reaction radius ``drone_repulsion_radius``: beyond it
      ``s = 0`` and the herd is the still herd.

    ``acceleration_scale`` multiplies the flocking law's terms (lattice, group objective, drones' push), not
    the grazing noise, whose size is set by its own keys.

    :param config: the cattle config.
    :param n_worlds: ``W``.
    :param dt: control period, s.

    :ivar target: ``(W, 2)`` each world's consensus point, m.
    :ivar heading: ``(W,)`` the consensus point's heading, rad.
    :ivar laggard: ``(W, n)`` bool, the cows that react late.
    :ivar lagged_push: ``(W, n, 2)`` the push the laggards feel, m/s^2.
    :ivar push_history: ``(W, L, n, 2)`` the pushes of the last ``L = round(delay / dt)`` steps, newest at
        ``history_head`` (laggards only; ``L = 0`` without a delay), m/s^2.
    :ivar steps: ``(W,)`` steps since each world's reset (the noise counter).
    :ivar keys: ``(W,)`` uint64, each world's noise key.
    """

    def __init__(self, config: CattleConfig, n_worlds: int, dt: float) -> None:
        self.config = config
        self.model = FlockingModel.from_config(config)
        self.dt = dt
        n = config.count
        self.target = np.zeros((n_worlds, 2))
        self.target[:] = config.group_objective.target
        self.heading = np.zeros(n_worlds)
        self.laggard = np.zeros((n_worlds, n), dtype=bool)
        self.lagged_push = np.zeros((n_worlds, n, 2))
        self._delay_steps = int(round(config.laggards.delay / dt)) if config.laggards.fraction > 0 else 0
        self.push_history = np.zeros((n_worlds, self._delay_steps, n, 2))
        self.history_head = 0
        self.steps = np.zeros(n_worlds, dtype=np.int64)
        self.keys = np.zeros(n_worlds, dtype=np.uint64)
        self._n_laggards = int(round(config.laggards.fraction * n))

    def reset(
        self,
        worlds: np.ndarray,
        herd_centre: np.ndarray,
        streams: list[np.random.SeedSequence] | None,
    ) -> None:
        """Start the herd state of ``worlds`` ``(k,)``: herd centres ``(k, 2)`` (m), and one seed sequence
        per world for its random terms (:func:`herdctl.world.scenario.cattle_stream`; None when the config
        draws nothing)."""
        cfg = self.config
        go = cfg.group_objective
        origin = np.asarray(herd_centre, dtype=float).reshape(-1, 2) if go.frame == "herd" else 0.0
        self.target[worlds] = origin + np.asarray(go.target, dtype=float)
        self.lagged_push[worlds] = 0.0
        self.push_history[worlds] = 0.0
        self.steps[worlds] = 0
        self.laggard[worlds] = False
        if streams is None:
            if cfg.stochastic:
                raise ValueError("the cattle config draws random numbers: reset needs a stream per world")
            return
        n = cfg.count
        for w, stream in zip(np.asarray(worlds).tolist(), streams, strict=True):
            # The same draws in the same order whichever terms are on: enabling one never moves another.
            rng = np.random.Generator(np.random.PCG64(stream))
            self.keys[w] = rng.integers(0, 2**64, dtype=np.uint64)
            self.heading[w] = rng.uniform(-np.pi, np.pi)
            self.laggard[w, rng.permutation(n)[: self._n_laggards]] = True

    def step(
        self,
        pos: FloatArray,
        vel: FloatArray,
        drone_pos: FloatArray | None = None,
        drone_mask: np.ndarray | None = None,
    ) -> tuple[FloatArray, FloatArray]:
        """One control period: the cows' new ``(pos, vel)``, each ``(W, n, 2)``.

        :param pos: cow positions ``(W, n, 2)``, m.
        :param vel: cow velocities ``(W, n, 2)``, m/s.
        :param drone_pos: drone positions ``(W, D, 2)``, m, or None for no drones.
        :param drone_mask: ``(W, D)`` bool, the drones that fly.
        """
        cfg = self.config
        model = self.model
        go = cfg.group_objective
        acc = model.alpha_term(pos, vel)
        if go.enabled:
            offset = pos - self.target[:, None, :]
            acc -= go.position_gain * offset / np.sqrt(1.0 + (offset * offset).sum(-1, keepdims=True))
            acc -= go.velocity_gain * vel
        closest = away = None
        if drone_pos is not None and drone_pos.shape[1] > 0:
            push, closest, away = model.drone_push(pos, drone_pos, drone_mask, nearest=cfg.panic.enabled)
            if self._n_laggards:
                felt = push
                if self._delay_steps:  # the push of delay_steps ago; this step's goes in its place
                    slot = self.history_head
                    felt = self.push_history[:, slot].copy()
                    self.push_history[:, slot] = push
                    self.history_head = (slot + 1) % self._delay_steps
                rate = min(1.0, self.dt / cfg.laggards.reaction_time)
                self.lagged_push += rate * (felt - self.lagged_push)
                push = np.where(self.laggard[..., None], self.lagged_push, push)
            acc += push
        if cfg.acceleration_scale != 1.0:
            acc *= cfg.acceleration_scale
        if cfg.grazing.enabled:
            g = cfg.grazing
            noise = counter_normals(self.keys, self.steps, 0, cfg.count)
            acc += g.speed_sd * math.sqrt(2.0 / (g.correlation_time * self.dt)) * noise
            acc -= vel / g.correlation_time
        max_speed: float | FloatArray = cfg.max_speed
        if cfg.panic.enabled and closest is not None:
            p = cfg.panic
            # exp of a large argument is inf and the fraction then 0: calm, without a warning.
            with np.errstate(over="ignore"):
                rise = 1.0 / (1.0 + np.exp((closest - p.radius) / p.sharpness))  # (W, n)
            rise[closest >= cfg.drone_repulsion_radius] = 0.0  # outside the flight zone: calm
            flight = cfg.max_speed + (p.flight_speed - cfg.max_speed) * rise
            max_speed = flight[..., None]
            if p.response_time > 0:  # flee at the flight speed, straight away from the drone
                acc += (rise / p.response_time)[..., None] * (flight[..., None] * away - vel)
        pos, vel = integrate(pos, vel, acc, self.dt, max_speed)
        if go.enabled and go.drift_speed > 0:
            if go.drift_turn_sd > 0:
                turn = counter_normals(self.keys, self.steps, 1, 1)[:, 0, 0]
                self.heading += go.drift_turn_sd * math.sqrt(self.dt) * turn
            self.target[:, 0] += go.drift_speed * self.dt * np.cos(self.heading)
            self.target[:, 1] += go.drift_speed * self.dt * np.sin(self.heading)
        self.steps += 1
        return pos, vel
