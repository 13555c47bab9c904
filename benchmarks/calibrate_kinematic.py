"""Fit the kinematic drone backend's response to herdctl's pybullet Crazyflie loop.

The script behind ``env.drone.time_constant`` and ``env.drone.max_acceleration`` in ``conf/env/default.yaml``:

    python benchmarks/calibrate_kinematic.py

prints the fitted values and the position and velocity RMS between the two backends over the fitting
flights (tests/test_pybullet_drones.py checks that the defaults are the fit's).
"""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

import numpy as np

from herdctl.config.schema import EnvConfig
from herdctl.world.drones import KinematicDrones
from herdctl.world.pybullet import PybulletDrones, fly, turning_commands


class KinematicFit(NamedTuple):
    """The kinematic backend's response fitted to the pybullet closed loop.

    Attributes:
        time_constant: s, ``DroneConfig.time_constant``.
        max_acceleration: m/s^2, ``DroneConfig.max_acceleration``.
        position_rms: m, planar position RMS between the backends over the fitting flights.
        velocity_rms: m/s, planar velocity RMS between the backends over the fitting flights.
    """

    time_constant: float
    max_acceleration: float
    position_rms: float
    velocity_rms: float


def fit_kinematic_response(
    env: EnvConfig | None = None, n_drones: int = 12, duration: float = 20.0, seed: int = 0
) -> KinematicFit:
    """Fit ``time_constant`` and ``max_acceleration`` of the kinematic backend to the pybullet closed loop.

    ``n_drones`` pybullet drones (one per world, so they cannot meet) fly :func:`turning_commands`;
    the kinematic backend flies the same commands, and Nelder-Mead minimises the mean squared planar
    position difference over all drones and steps. Position, not velocity, is the criterion: it is what
    herding and the agreement test depend on, and it weighs each lag by the offset it leaves behind.
    ``time_constant`` is kept >= the control period, below which the kinematic Euler step rings. The
    search starts from the best point of a coarse grid, so it does not depend on the current defaults.
    Deterministic: same arguments, same result. This is the script behind the defaults in
    ``DroneConfig`` and ``conf/env/default.yaml``; run ``python benchmarks/calibrate_kinematic.py``.
    """
    from scipy.optimize import minimize

    env = EnvConfig(backend="pybullet") if env is None else env
    commands = turning_commands(duration, env.dt, n_drones, seed, env.drone.max_speed)[:, :, None, :]
    rigid = PybulletDrones.from_env(env, n_drones, 1)
    try:
        rigid_pos, rigid_vel = fly(rigid, commands)
    finally:
        rigid.close()

    def kinematic(params: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        drone = dataclasses.replace(env.drone, time_constant=params[0], max_acceleration=params[1])
        return fly(KinematicDrones(drone, n_drones, 1, env.dt), commands)

    def mean_square_offset(params: np.ndarray) -> float:
        return float(((kinematic(params)[0] - rigid_pos) ** 2).sum(-1).mean())

    # The objective has more than one basin (one at the time-constant bound): start from the best point
    # of a coarse log grid, so the result does not depend on the current defaults.
    grid = [
        np.array([tau, acc]) for tau in np.geomspace(env.dt, 1.0, 7) for acc in np.geomspace(1.0, 10.0, 7)
    ]
    start = min(grid, key=mean_square_offset)
    result = minimize(
        mean_square_offset,
        x0=start,
        method="Nelder-Mead",
        bounds=[(env.dt, 2.0), (0.5, 50.0)],
        options={"xatol": 1e-4, "fatol": 1e-8},
    )
    pos, vel = kinematic(result.x)
    return KinematicFit(
        time_constant=float(result.x[0]),
        max_acceleration=float(result.x[1]),
        position_rms=float(np.sqrt(((pos - rigid_pos) ** 2).sum(-1).mean())),
        velocity_rms=float(np.sqrt(((vel - rigid_vel) ** 2).sum(-1).mean())),
    )


if __name__ == "__main__":
    fit = fit_kinematic_response()
    print(
        f"env.drone.time_constant: {fit.time_constant:.3f}  # s\n"
        f"env.drone.max_acceleration: {fit.max_acceleration:.2f}  # m/s^2\n"
        f"(over the fitting flights: position RMS {fit.position_rms:.3f} m, "
        f"velocity RMS {fit.velocity_rms:.3f} m/s)"
    )
