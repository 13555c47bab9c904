"""Cattle: Olfati-Saber alpha-lattice flocking, batched over worlds (paper eq. 1, FACTS section 1).

Every array carries the world dimension first: positions and velocities are ``(W, n, 2)`` in metres and
metres per second. Cow-cow terms are evaluated only over the pairs inside the interaction range: found by
one vectorised distance test up to ``dense_max_cows`` cows a world, by a KD-tree beyond, so that a 200-cow
herd costs work in proportion to its neighbours, not to ``n^2``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from herdctl.config import CattleConfig

FloatArray = np.ndarray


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
        """Acceleration of every cow, ``(W, n, 2)``.

        Args:
            pos: cow positions ``(W, n, 2)``, m.
            vel: cow velocities ``(W, n, 2)``, m/s.
            drone_pos: drone positions ``(W, D, 2)``, m, or None for no drones.
            drone_mask: ``(W, D)`` bool, True for drones that fly this episode.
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
        return acc

    def neighbour_pairs(self, pos: FloatArray) -> tuple[np.ndarray, np.ndarray]:
        """Pairs ``(i, j)`` of cows closer than the interaction range, as flat indices into
        ``pos.reshape(-1, 2)``: each unordered pair once, ``i < j``, never across worlds.

        Small herds test all pairs at once (a few vector operations over ``(W, n, n)``); past
        ``dense_max_cows`` a KD-tree finds the pairs, so the cost follows the number of neighbours.
        """
        worlds, n, _ = pos.shape
        r = self.config.interaction_range
        if n <= self.config.dense_max_cows:
            upper_i, upper_j = np.triu_indices(n, k=1)
            dx = pos[:, upper_j, 0] - pos[:, upper_i, 0]  # (W, n(n-1)/2), each unordered pair once
            dy = pos[:, upper_j, 1] - pos[:, upper_i, 1]
            world, pair = np.nonzero(dx * dx + dy * dy < r * r)
            return world * n + upper_i[pair], world * n + upper_j[pair]
        flat = pos.reshape(-1, 2)
        # Shift each world far from the others so that one tree finds the pairs of all worlds at once.
        extent = float(np.abs(flat).max())
        stride = 4.0 * extent + 10.0 * r + 1.0
        shifted = flat.copy()
        shifted[:, 0] += np.repeat(np.arange(worlds) * stride, n)
        pairs = cKDTree(shifted).query_pairs(r, output_type="ndarray")
        return pairs[:, 0], pairs[:, 1]

    def alpha_term(self, pos: FloatArray, vel: FloatArray) -> FloatArray:
        """Paper eq. (1), (W, n, 2): c1a sum_j phi_alpha(||q_ij||_s) n_ij + c2a sum_j a_ij (p_j - p_i)."""
        worlds, n, _ = pos.shape
        i, j = self.neighbour_pairs(pos)
        flat_pos = pos.reshape(-1, 2)
        flat_vel = vel.reshape(-1, 2)
        dq = flat_pos[j] - flat_pos[i]
        d2 = (dq * dq).sum(-1)
        w, a = self.pair_weights(d2)
        # Two cows exactly on top of each other have no direction to repel along: use -x for the lower
        # index and +x for the higher, so that they separate deterministically instead of staying merged.
        coincident = d2 == 0.0
        if coincident.any():
            dq[coincident, 0] = 1.0
        dp = flat_vel[j] - flat_vel[i]
        # Both terms are antisymmetric in (i, j): cow j receives the negation of what cow i receives.
        contribution = (self.config.gradient_gain * w)[:, None] * dq + (self.config.consensus_gain * a)[
            :, None
        ] * dp
        receivers = np.concatenate([i, j])
        total = worlds * n
        acc = np.empty((total, 2))
        for axis in range(2):
            c = contribution[:, axis]
            acc[:, axis] = np.bincount(receivers, weights=np.concatenate([c, -c]), minlength=total)
        return acc.reshape(worlds, n, 2)

    def drone_repulsion(
        self, pos: FloatArray, drone_pos: FloatArray, drone_mask: np.ndarray | None
    ) -> FloatArray:
        """Push of the drones on every cow, ``(W, n, 2)``: an inverse-distance law inside the repulsion
        radius, softened so that it stays finite when a drone sits exactly on a cow."""
        cfg = self.config
        dx = pos[:, :, None, 0] - drone_pos[:, None, :, 0]  # (W, n, D): cow - drone
        dy = pos[:, :, None, 1] - drone_pos[:, None, :, 1]
        dist = np.sqrt(dx * dx + dy * dy)
        soft = cfg.drone_repulsion_softening
        # Positive exactly inside the radius, so clipping at 0 applies the cutoff.
        magnitude = cfg.drone_repulsion_gain * (
            1.0 / (dist + soft) - 1.0 / (cfg.drone_repulsion_radius + soft)
        )
        np.maximum(magnitude, 0.0, out=magnitude)
        if drone_mask is not None:
            magnitude *= drone_mask[:, None, :]
        # Along the unit vector away from the drone; at distance 0, dx = dy = 0 and the push is 0.
        magnitude /= np.maximum(dist, 1e-12)
        out = np.empty(pos.shape)
        out[..., 0] = (magnitude * dx).sum(-1)
        out[..., 1] = (magnitude * dy).sum(-1)
        return out


def integrate(
    pos: FloatArray, vel: FloatArray, acc: FloatArray, dt: float, max_speed: float
) -> tuple[FloatArray, FloatArray]:
    """Semi-implicit Euler step with the speed capped at ``max_speed``; returns new ``(pos, vel)``."""
    vel = vel + acc * dt
    speed = np.sqrt((vel * vel).sum(-1, keepdims=True))
    vel = vel * np.minimum(1.0, max_speed / np.maximum(speed, 1e-12))
    return pos + vel * dt, vel
