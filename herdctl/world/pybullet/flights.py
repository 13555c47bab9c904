"""Test flights for a drone backend: herder-like velocity commands and a loop that flies them (used by the
kinematic calibration, the pybullet benchmark and the backends' agreement tests)."""

from __future__ import annotations

import math

import numpy as np

from herdctl.world.drones import DroneBackend


def turning_commands(
    duration: float, dt: float, n_drones: int, seed: int, max_speed: float = 2.5
) -> np.ndarray:
    """Piecewise-constant velocity commands ``(T, n_drones, 2)`` in m/s, like a herder's: every 1 to 3 s
    a new speed in ``[0.2, 1] * max_speed`` and a turn of up to 135 degrees either way."""
    rng = np.random.default_rng(seed)
    steps = round(duration / dt)
    commands = np.zeros((steps, n_drones, 2))
    for drone in range(n_drones):
        heading, step = rng.uniform(-math.pi, math.pi), 0
        while step < steps:
            length = round(rng.uniform(1.0, 3.0) / dt)
            speed = rng.uniform(0.2, 1.0) * max_speed
            heading += math.radians(rng.uniform(-135.0, 135.0))
            commands[step : step + length, drone] = speed * math.cos(heading), speed * math.sin(heading)
            step += length
    return commands


def fly(
    backend: DroneBackend, commands: np.ndarray, start: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Reset every world of ``backend`` with all slots flying and follow ``commands`` ``(T, W, D, 2)``.

    :param backend: any drone backend.
    :param commands: planar velocity commands per control step, m/s.
    :param start: spawn positions ``(W, D, 2)``, m; default all at the origin.

    :return: Planar positions and velocities after each step, both ``(T, W, D, 2)``.
    """
    steps, n_worlds, n_slots, _ = commands.shape
    start = np.zeros((n_worlds, n_slots, 2)) if start is None else start
    backend.reset(np.arange(n_worlds), start, np.ones((n_worlds, n_slots), dtype=bool))
    positions, velocities = np.empty_like(commands), np.empty_like(commands)
    for step in range(steps):
        backend.step(commands[step])
        positions[step], velocities[step] = backend.position, backend.velocity
    return positions, velocities
