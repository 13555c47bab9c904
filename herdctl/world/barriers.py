"""Braking-distance control barrier functions for drones that cannot stop at once.

A drone that closes on an obstacle at speed ``-s`` (``s = x_hat^T v_ij`` the rate at which the distance
grows) needs ``s^2 / (2 A)`` metres to stop when it can brake at ``A``. The braking-distance barriers of
Wang, Ames and Egerstedt ("Safety barrier certificates for collisions-free multirobot systems", IEEE T-RO
2017) keep that stopping distance inside the margin left to a distance bound:

- minimum distance ``D_s``: ``h = sqrt(2 A (r - D_s)) + s >= 0``;
- maximum distance ``D``: ``h = sqrt(2 A (D - r)) - s >= 0``.

A barrier on the velocity alone (``s >= -gain (r - D_s)``) is not enough for herdctl's drones: they follow
their velocity command with a lag (``env.drone.time_constant``) under an acceleration bound, so a drone told
to stop still covers ground. These barriers are written on the acceleration, which the kinematic backend
realises exactly from a velocity command (``u = (v_cmd - v) / tau`` inside its bound).

Both the CBF herder's QP (:mod:`herdctl.control.cbf`) and the world's safety shield
(:mod:`herdctl.world.shield`) build their rows from :func:`min_distance_barrier` and
:func:`max_distance_barrier`, so the two share one definition.
"""

from __future__ import annotations

import numpy as np

TINY = 1e-9  # m, floor of distances used as divisors
ROOT_FLOOR = 1e-6  # m, floor of the barriers' distance to their boundary under the square root


def min_distance_barrier(
    r: np.ndarray, closing: np.ndarray, speed_sq: np.ndarray, distance: float, accel: float
) -> tuple[np.ndarray, np.ndarray]:
    """``(h, L_f h)`` of the minimum-distance barrier ``h = sqrt(2 A (r - D_s)) + s``.

    Its derivative along the motion is ``h_dot = x_hat^T (u_i - u_j) + L_f h`` with
    ``L_f h = (|v_ij|^2 - s^2) / r + A s / sqrt(2 A (r - D_s))``, ``u_i, u_j`` the two
    accelerations (Wang et al. 2017).

    :param r: distances ``||x_i - x_j||``, m (any shape; finite).
    :param closing: ``s = x_hat^T v_ij``, m/s, with ``x_hat`` the unit vector from ``j`` to ``i`` and
        ``v_ij = v_i - v_j`` (negative while the two close in).
    :param speed_sq: ``|v_ij|^2``, m^2/s^2.
    :param distance: ``D_s``, m; inside it the root is floored at :data:`ROOT_FLOOR`.
    :param accel: ``A``, the braking acceleration budgeted for the pair, m/s^2.
    """
    root = np.sqrt(2.0 * accel * np.maximum(r - distance, ROOT_FLOOR))
    h = root + closing
    lie_f = (speed_sq - closing**2) / np.maximum(r, TINY) + accel * closing / root
    return h, lie_f


def max_distance_barrier(
    r: np.ndarray, closing: np.ndarray, speed_sq: np.ndarray, distance: float, accel: float
) -> tuple[np.ndarray, np.ndarray]:
    """``(h, L_f h)`` of the maximum-distance barrier ``h = sqrt(2 A (D - r)) - s``.

    ``h_dot = -x_hat^T (u_i - u_j) + L_f h`` with
    ``L_f h = -(|v_ij|^2 - s^2) / r - A s / sqrt(2 A (D - r))``. Arguments as
    :func:`min_distance_barrier`, ``distance`` being ``D``.
    """
    root = np.sqrt(2.0 * accel * np.maximum(distance - r, ROOT_FLOOR))
    h = root - closing
    lie_f = -(speed_sq - closing**2) / np.maximum(r, TINY) - accel * closing / root
    return h, lie_f
