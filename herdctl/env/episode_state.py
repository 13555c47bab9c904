"""The state of a :class:`herdctl.env.core.HerdingEnvCore`'s episodes in progress, for checkpoints: captured
as arrays and put back, so that a resumed training run goes on with the same episodes (the core inherits it).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from herdctl.world import HerdingWorld


class EpisodeStateMixin:
    """``get_state`` and ``set_state`` of :class:`herdctl.env.core.HerdingEnvCore`, which inherits them: they
    read and write the core's world and the per-episode arrays declared below, and ``set_state`` ends by
    calling the core's :meth:`~herdctl.env.core.HerdingEnvCore.observe`."""

    world: HerdingWorld
    _action_buffer: np.ndarray
    _previous_centroid_distance: np.ndarray
    _previous_goal_distance: np.ndarray
    _spacing_held: np.ndarray
    _started: bool
    n_worlds: int

    _WORLD_STATE = ("cattle_pos", "cattle_vel", "steps", "scenario_id", "episodes_started")

    def get_state(self) -> dict[str, np.ndarray] | None:
        """Everything that decides how the episodes in progress go on, each array ``(W, ...)`` (copies): the
        cattle, the drone backend's state (``drones/...``), step and scenario counters, the action buffers,
        the previous centroid distances and the spacing success test's hold timers. None before the first
        reset. Observations are not kept: every step writes them anew from this state.

        :raises herdctl.world.drones.StateNotRestorable: the drone backend's state cannot be captured.
        """
        if not self._started:
            return None
        w = self.world
        state = {name: getattr(w, name).copy() for name in self._WORLD_STATE}
        state.update({f"drones/{k}": v for k, v in w.drones.get_state().items()})
        state["action_buffer"] = self._action_buffer.copy()
        state["previous_centroid_distance"] = self._previous_centroid_distance.copy()
        state["spacing_held"] = self._spacing_held.copy()  # the success test's hold timer, s
        if w.has_goal:  # task=drive: where each world's paddock is, and the goal term's last distance
            state["goal_centre"] = w.goal_centre.copy()
            state["previous_goal_distance"] = self._previous_goal_distance.copy()
        return state

    def set_state(self, state: dict[str, np.ndarray]) -> None:
        """Continue from what :meth:`get_state` returned (of a core with this config and world count); the
        observations are recomputed from it."""
        expected = {*self._WORLD_STATE, "action_buffer", "previous_centroid_distance"}
        missing = sorted(expected - set(state))
        if missing:
            raise ValueError(f"environment state lacks {', '.join(missing)}")
        w = self.world
        for name in self._WORLD_STATE:
            current = getattr(w, name)
            value = np.asarray(state[name], dtype=current.dtype)
            if value.shape != current.shape:
                raise ValueError(
                    f"environment state {name} has shape {value.shape}: expected {current.shape}"
                )
            current[...] = value
        w.drones.set_state({k.split("/", 1)[1]: v for k, v in state.items() if k.startswith("drones/")})
        for name, current in (
            ("action_buffer", self._action_buffer),
            ("previous_centroid_distance", self._previous_centroid_distance),
        ):
            value = np.asarray(state[name], dtype=current.dtype)
            if value.shape != current.shape:
                raise ValueError(
                    f"environment state {name} has shape {value.shape}: expected {current.shape}"
                )
            current[...] = value
        # A state saved before the hold timer was kept (older checkpoints) restarts every hold.
        held = np.asarray(state.get("spacing_held", np.zeros(self.n_worlds)), dtype=float)
        if held.shape != self._spacing_held.shape:
            raise ValueError(
                f"environment state spacing_held has shape {held.shape}: expected {self._spacing_held.shape}"
            )
        self._spacing_held[...] = held
        if w.has_goal:
            if "goal_centre" not in state:
                raise ValueError("environment state lacks goal_centre (saved without task=drive)")
            w.goal_centre[...] = np.asarray(state["goal_centre"], dtype=float).reshape(w.goal_centre.shape)
            self._previous_goal_distance[...] = np.asarray(state["previous_goal_distance"], dtype=float)
        self._started = True
        self.observe()
