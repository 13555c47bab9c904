"""A random herder: the floor every controller must beat.

Each drone flies a random velocity, uniform in the disc of the drones' top speed, held for ``hold`` seconds
then drawn afresh. The stream depends on the seed and the worlds' scenario ids alone, so a paired
evaluation gives the same random flights to the same scenario.
"""

from __future__ import annotations

import numpy as np

from herdctl.control.base import Controller
from herdctl.world import HerdingWorld


class RandomController(Controller):
    """Uniform random velocity commands, piecewise constant over ``hold`` seconds.

    :param seed: seed of the per-world random streams (each world's stream also keys on its scenario id).
    :param hold: seconds a drawn command is held (0 draws every step).
    """

    def __init__(self, seed: int = 0, hold: float = 1.0) -> None:
        if hold < 0:
            raise ValueError(f"hold={hold} is out of range: allowed >= 0 s")
        self.seed = seed
        self.hold = hold
        self._rngs: list[np.random.Generator] = []
        self._command = np.zeros((0, 0, 2))
        self._age = np.zeros(0, dtype=np.int64)

    def reset(self, world: HerdingWorld, worlds: np.ndarray | None = None) -> None:
        if len(self._rngs) != world.n_worlds or self._command.shape[1] != world.n_slots:
            self._rngs = [np.random.default_rng(0) for _ in range(world.n_worlds)]
            self._command = np.zeros((world.n_worlds, world.n_slots, 2))
            self._age = np.zeros(world.n_worlds, dtype=np.int64)
            worlds = None
        idx = np.arange(world.n_worlds) if worlds is None else np.asarray(worlds, dtype=np.int64).reshape(-1)
        for w in idx:
            key = (int(world.scenario_id[w]) + 1,)  # -1 before any scenario: still a valid key
            self._rngs[w] = np.random.Generator(
                np.random.PCG64(np.random.SeedSequence(self.seed, spawn_key=key))
            )
        self._age[idx] = 0

    def act(self, world: HerdingWorld) -> np.ndarray:
        """``(W, D, 2)`` m/s: the held commands, redrawn in the worlds whose hold has run out."""
        period = max(1, round(self.hold / world.dt))
        speed = world.config.env.drone.max_speed
        for w in np.flatnonzero(self._age % period == 0):
            rng = self._rngs[w]
            angle = rng.uniform(0.0, 2.0 * np.pi, world.n_slots)
            radius = speed * np.sqrt(rng.uniform(0.0, 1.0, world.n_slots))
            self._command[w, :, 0] = radius * np.cos(angle)
            self._command[w, :, 1] = radius * np.sin(angle)
        self._age += 1
        return self._command * world.drone_mask[..., None]
