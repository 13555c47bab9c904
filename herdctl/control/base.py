"""The contract of a controller: what drives the drones of a batched :class:`~herdctl.world.HerdingWorld`.

A controller sees the whole world (positions and velocities ``(W, D, 2)``, the ``(W, D)`` active mask, the
cattle ``(W, n, 2)``) and returns one planar velocity command per drone slot, ``(W, D, 2)`` in m/s, the
input of :meth:`HerdingWorld.step`. A rule-based herder reads the state directly; a learned policy wraps
the environment's observation function and its actor, and keeps to the same two calls.

Typical loop::

    world.reset(scenario_ids=ids, drone_counts=8)
    controller.reset(world)
    for _ in range(steps):
        world.step(controller.act(world))
"""

from __future__ import annotations

import abc

import numpy as np

from herdctl.world import HerdingWorld


class Controller(abc.ABC):
    """Maps the state of ``W`` worlds to planar velocity commands for their ``D`` drone slots.

    Controllers may keep per-world memory (histories, phases, RNG state). :meth:`reset` clears it for the
    worlds that started new episodes; :meth:`act` is called once per control step, after any reset and
    before :meth:`HerdingWorld.step`.
    """

    @abc.abstractmethod
    def reset(self, world: HerdingWorld, worlds: np.ndarray | None = None) -> None:
        """Clear the memory of ``worlds`` (indices ``(k,)``; default all), which have just been reset.

        The first call also sizes the controller for ``world`` (``W`` worlds, ``D`` slots).
        """

    @abc.abstractmethod
    def act(self, world: HerdingWorld) -> np.ndarray:
        """Velocity commands ``(W, D, 2)`` in m/s for the current state; inactive slots get 0."""

    def close(self) -> None:
        """Release resources (a learned policy's device memory, say); rule-based controllers hold none."""
