"""The batched herding world: ``W`` episodes of cattle and drones stepping together.

Shapes: cattle ``(W, n, 2)``; drones ``(W, D, 2)`` over ``D = drones.max`` slots with a ``(W, D)`` mask of
the drones that fly. The world knows physics only: no observations, rewards or episode ends (the
environment layer adds those). Every velocity command passes the world's safety shield
(:mod:`herdctl.world.shield`, config ``shield``) before the drones fly it, whoever sent it.
"""

from __future__ import annotations

import numpy as np

from herdctl.config.schema import WorldConfig
from herdctl.world.backends import make_backend
from herdctl.world.cattle import FlockingModel, Herd
from herdctl.world.drones import DroneBackend
from herdctl.world.goal import goal_centres
from herdctl.world.scenario import cattle_stream, sample_scenarios, training_ids
from herdctl.world.shield import Shield, ShieldReport

# Entropy word of the cattle streams of scenes set by hand (reset_cattle without scenario ids), so that they
# never coincide with a scenario's stream.
_SCENE_STREAM = 0x7363656E


class HerdingWorld:
    """``n_worlds`` herding episodes stepped as NumPy arrays.

    :param config: validated on construction.
    :param n_worlds: number of worlds ``W``.
    :param seed: experiment seed; with the scenario ids it fixes every episode's start.

    :ivar shield: the safety shield (``None`` with ``shield=off``).
    :ivar shield_report: :class:`ShieldReport` of the last step (all False / 0 with the shield off).
    :ivar goal_centre: ``(W, 2)`` the centre of each world's goal paddock, m (``task=drive``; zeros without
        one, :attr:`has_goal`); its radius is ``config.env.goal.radius`` (:mod:`herdctl.world.goal`).
    """

    def __init__(self, config: WorldConfig, n_worlds: int, seed: int = 0) -> None:
        config.validate()
        if n_worlds < 1:
            raise ValueError(f"n_worlds={n_worlds} must be >= 1")
        self.config = config
        self.n_worlds = n_worlds
        self.seed = seed
        self.n_slots = config.drones.max
        self.n_cows = config.env.cattle.count
        self.dt = config.env.dt
        self.herd = Herd(config.env.cattle, n_worlds, self.dt)
        self.flocking: FlockingModel = self.herd.model
        self.drones: DroneBackend = make_backend(config.env, n_worlds, self.n_slots)
        self.shield = (
            Shield(config.shield, config.env.drone, config.env.cattle.max_speed)
            if config.shield.enabled
            else None
        )
        self.shield_report = ShieldReport.zeros(n_worlds, self.n_slots)
        self.cattle_pos = np.zeros((n_worlds, self.n_cows, 2))
        self.cattle_vel = np.zeros((n_worlds, self.n_cows, 2))
        self.steps = np.zeros(n_worlds, dtype=np.int64)  # control steps since each world's reset
        self.scenario_id = np.full(n_worlds, -1, dtype=np.int64)
        self.episodes_started = np.zeros(n_worlds, dtype=np.int64)
        self.has_goal = config.env.goal.enabled
        self.goal_radius = config.env.goal.radius
        self.goal_centre = np.zeros((n_worlds, 2))

    # -- views ------------------------------------------------------------------------------------------
    @property
    def drone_pos(self) -> np.ndarray:
        """``(W, D, 2)`` drone positions, m."""
        return self.drones.position

    @property
    def drone_vel(self) -> np.ndarray:
        """``(W, D, 2)`` drone velocities, m/s."""
        return self.drones.velocity

    @property
    def drone_mask(self) -> np.ndarray:
        """``(W, D)`` bool, True for the drones that fly."""
        return self.drones.mask

    @property
    def drone_count(self) -> np.ndarray:
        """``(W,)`` drones flying in each world."""
        return self.drones.mask.sum(axis=1)

    # -- lifecycle --------------------------------------------------------------------------------------
    def reset(
        self,
        worlds: np.ndarray | None = None,
        scenario_ids: np.ndarray | None = None,
        drone_counts: np.ndarray | int | None = None,
    ) -> None:
        """Start new episodes in ``worlds`` (default all).

        Without ``scenario_ids``, world ``w`` takes the training split's id
        ``2**32 + episodes_started[w] * W + w`` (:func:`herdctl.world.scenario.training_ids`): every episode
        of a training run gets a scenario of its own, the same ones for the same seed, never an evaluation's.
        """
        idx = np.arange(self.n_worlds) if worlds is None else np.asarray(worlds, dtype=np.int64).reshape(-1)
        if idx.size == 0:
            return
        if scenario_ids is None:
            ids = training_ids(self.episodes_started[idx], idx, self.n_worlds)
        else:
            ids = np.asarray(scenario_ids, dtype=np.int64).reshape(-1)
            if ids.shape != idx.shape:
                raise ValueError(f"{ids.size} scenario ids for {idx.size} worlds")
        scenario = sample_scenarios(self.config, self.seed, ids, drone_counts)
        self.reset_cattle(idx, scenario.cattle_xy, scenario.herd_centre, ids)
        self.drones.reset(idx, scenario.drone_xy, scenario.drone_mask)
        self.steps[idx] = 0
        self.scenario_id[idx] = ids
        self.episodes_started[idx] += 1

    def reset_cattle(
        self,
        worlds: np.ndarray,
        cattle_xy: np.ndarray,
        herd_centre: np.ndarray | None = None,
        scenario_ids: np.ndarray | None = None,
    ) -> None:
        """Place the cows of ``worlds`` ``(k,)`` at ``cattle_xy`` ``(k, n, 2)`` (m), at rest, and restart
        their herd state (consensus point, noise, laggards) from their scenarios' cattle streams, and
        place their goal paddocks (``task=drive``) from the herd centre.

        ``herd_centre`` ``(k, 2)`` defaults to the cows' mean. Without ``scenario_ids`` (a scene set by
        hand) world ``w``'s stream is the scene stream ``w`` of the seed.
        """
        idx = np.asarray(worlds, dtype=np.int64).reshape(-1)
        xy = np.asarray(cattle_xy, dtype=float).reshape(idx.size, self.n_cows, 2)
        self.cattle_pos[idx] = xy
        self.cattle_vel[idx] = 0.0
        centre = xy.mean(axis=1) if herd_centre is None else herd_centre
        if self.has_goal:
            self.goal_centre[idx] = goal_centres(self.config.env.goal, centre, self.seed, scenario_ids)
        streams = None
        if self.config.env.cattle.stochastic:
            if scenario_ids is None:
                scene = [self.seed, _SCENE_STREAM]
                streams = [np.random.SeedSequence(scene, spawn_key=(int(w),)) for w in idx]
            else:
                streams = [cattle_stream(self.seed, int(s)) for s in np.asarray(scenario_ids).reshape(-1)]
        self.herd.reset(idx, centre, streams)

    def step(self, velocity_command: np.ndarray) -> None:
        """Advance all worlds one control period.

        :param velocity_command: planar drone velocity commands ``(W, D, 2)``, m/s (clipped to the top speed),
            filtered by the safety shield first unless ``shield=off``; :attr:`shield_report` says what
            it did.
        """
        if self.shield is not None:
            velocity_command, self.shield_report = self.shield.filter(
                np.asarray(velocity_command, dtype=float),
                self.drone_pos,
                self.drone_vel,
                self.drone_mask,
                self.cattle_pos,
            )
        cattle = self.herd.step(self.cattle_pos, self.cattle_vel, self.drone_pos, self.drone_mask)
        self.drones.step(velocity_command)
        self.cattle_pos, self.cattle_vel = cattle
        self.steps += 1

    def own_state(self) -> np.ndarray:
        """``(W, D, 10)`` the drones' own state (see :data:`herdctl.world.drones.OWN_STATE_FIELDS`)."""
        return self.drones.own_state()

    def close(self) -> None:
        self.drones.close()
