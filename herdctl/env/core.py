"""The batched herding environment: ``W`` worlds x ``D`` drone slots, in NumPy.

Agents: the drones that fly, ``drones.min`` to ``drones.max`` per episode (paper: 4 to 12), in slots
``0 .. count - 1`` of each world; the other slots are padding (mask 0, zero observation, zero reward).

Action: per drone ``a = (a_x, a_y)`` in [-1, 1]^2. Values outside are clipped to [-1, 1], then the vector is
scaled down onto the unit disc if longer than 1, and the commanded planar velocity is
``v_cmd = env.drone.max_speed * a`` (m/s): the square of actions maps onto the disc of reachable velocities,
direction kept, ``|a| = 1`` is top speed (2.5 m/s).

Observation: paper eq. (8), ``(W, D, obs_size)`` float32 in [-1, 1] (layout: :mod:`herdctl.env.layout`).
Global state (critic only, never in the observation): ``(W, state_size)`` from :meth:`global_state`.
Reward: :mod:`herdctl.env.rewards`, every term reported each step. Episode ends:
:mod:`herdctl.env.terminations`.

The core does not reset finished worlds by itself: :meth:`step` returns the last observation of an episode
and the adaptors (:class:`herdctl.env.HerdingVecEnv`, :class:`herdctl.env.HerdingParallelEnv`) call
:meth:`reset` for the worlds that ended. Everything is a function of the seed and the scenario ids: the
same seed gives the same episodes.
"""

from __future__ import annotations

from types import ModuleType
from typing import NamedTuple

import numpy as np

from herdctl import metrics
from herdctl.env.config import HerdingEnvConfig, TaskConfig
from herdctl.env.episode_state import EpisodeStateMixin
from herdctl.env.layout import Layout, observation_layout, state_layout
from herdctl.env.observation import Geometry, ObservationBuilder, geometry, write_global_state
from herdctl.env.reward_model import RewardModel
from herdctl.env.rewards import success_bonus, terminal_bonus
from herdctl.env.terminations import (
    ENDINGS,
    FAILURES,
    failure_conditions,
    hold_progress,
    spacing_within,
    success_condition,
    success_enabled,
)
from herdctl.world import HerdingWorld
from herdctl.world.scenario import training_ids
from herdctl.world.shield import ShieldReport

# Entropy word of the drone-count stream, so that it never coincides with a stream of the world's scenarios.
_DRONE_COUNT_STREAM = 0x64726F6E


def _kernel() -> ModuleType:
    """:mod:`herdctl.world.step_kernel`, imported on first use (importing numba takes about 0.8 s)."""
    from herdctl.world import step_kernel

    return step_kernel


class StepResult(NamedTuple):
    """One step of every world.

    :param obs: ``(W, D, obs_size)`` float32, the observation after the step (an episode's last one where it
        ended); the core's own buffer, which :meth:`HerdingEnvCore.reset` overwrites: copy what you keep.
    :param reward: ``(W, D)`` float32, the weighted total; 0 in padded slots.
    :param terms: name -> ``(W, D)`` float64, every unweighted reward term
        (``herdctl.env.reward_model.TERM_NAMES``).
    :param terminated: ``(W,)`` bool, the episode ended by a termination (failure or success).
    :param truncated: ``(W,)`` bool, the episode hit the time limit (and did not terminate).
    :param endings: name -> ``(W,)`` bool for every name of :data:`herdctl.env.terminations.ENDINGS`.
    :param mask: ``(W, D)`` bool, the drones that flew this step.
    :param centroid_distance: ``(W,)`` m, after the step.
    :param shield: what the safety shield did to this step's commands, per drone (all False / 0 with
        ``shield=off``).
    """

    obs: np.ndarray
    reward: np.ndarray
    terms: dict[str, np.ndarray]
    terminated: np.ndarray
    truncated: np.ndarray
    endings: dict[str, np.ndarray]
    mask: np.ndarray
    centroid_distance: np.ndarray
    shield: ShieldReport | None = None


class HerdingEnvCore(EpisodeStateMixin):
    """``n_worlds`` herding episodes of the paper's learning problem, stepped together.

    :param config: the environment config (validated here).
    :param n_worlds: number of worlds ``W``.
    :param seed: experiment seed; world ``w``'s ``e``-th episode is scenario ``2**32 + e * W + w`` of this
        seed, in the training split (:data:`herdctl.world.scenario.SPLITS`), apart from every evaluation.
    :param world_offset: global index of world 0, for a core that steps a shard of a bigger environment
        (:mod:`herdctl.env.shards`): its world ``w`` plays scenario
        ``2**32 + e * total_worlds + world_offset + w``.
    :param total_worlds: worlds of the whole environment (default ``n_worlds``).

    :ivar layout: the observation :class:`Layout`; ``obs_size = layout.size``.
    :ivar state_layout: the global-state :class:`Layout`; ``state_size = state_layout.size``.
    :ivar world: the :class:`HerdingWorld` underneath.
    """

    def __init__(
        self,
        config: HerdingEnvConfig,
        n_worlds: int,
        seed: int = 0,
        world_offset: int = 0,
        total_worlds: int | None = None,
    ) -> None:
        config.validate()
        total = n_worlds if total_worlds is None else total_worlds
        if not 0 <= world_offset <= total - n_worlds:
            last = world_offset + n_worlds - 1
            raise ValueError(f"worlds {world_offset}..{last} are not in 0..{total - 1}")
        self.config = config
        self.world = HerdingWorld(config.world, n_worlds, seed)
        self.n_worlds = n_worlds
        self.world_offset = world_offset
        self.total_worlds = total
        self.n_slots = self.world.n_slots
        self.layout: Layout = observation_layout(config.obs, config.world)
        self.state_layout: Layout = state_layout(config.world, config.obs)
        self.obs_size = self.layout.size
        self.state_size = self.state_layout.size
        self._builder = ObservationBuilder(self.layout, config.obs, config.world)
        self._buffer_steps = config.obs.action_buffer_steps(config.world)
        self._action_buffer = np.zeros((n_worlds, self.n_slots, self._buffer_steps, 2))
        self._obs = np.zeros((n_worlds, self.n_slots, self.obs_size), dtype=np.float32)
        self._previous_centroid_distance = np.zeros(n_worlds)
        self._spacing_held = np.zeros(n_worlds)  # s the spacing success test has held (authors' hold timer)
        self._previous_goal_distance = np.zeros(n_worlds)  # m, herd centroid to goal (task=drive)
        env = config.world.env
        self._max_centroid_change = (env.drone.max_speed + env.cattle.max_speed) * env.dt
        self._max_drone_step = env.drone.max_speed * env.dt
        self._started = False
        self.set_task(config.task)

    # -- task (curriculum) -----------------------------------------------------------------------------------
    @property
    def task(self) -> TaskConfig:
        """The current task: reward weights and parameters, terminations, episode length, drone counts."""
        return self._task

    def set_task(self, task: TaskConfig) -> None:
        """Switch to another task (a curriculum level); validated against the environment's slots.

        Rewards and terminations apply from the next step, a shorter episode length truncates at the next
        step any world already past it, and the drone count range applies from each world's next reset.
        """
        task.validate(self.config.world)
        self._task = task
        env = self.config.world.env
        self._reward = RewardModel(
            task.reward,
            self._max_centroid_change,
            self._max_drone_step,
            max_herd_step=env.cattle.max_speed * env.dt,
        )
        self._spacing_held[:] = 0.0
        self.max_steps = task.termination.episode_steps(self.config.world)
        self._k_drones = max(
            self.config.obs.neighbour_drones,
            task.reward.drone_drone.neighbours,
            task.reward.ring.spacing_neighbours if self._reward.uses_ring else 1,
            1,
        )
        self._k_cows = max(
            self.config.obs.cattle_slots(self.config.world), task.reward.drone_cattle.nearest_cows
        )

    # -- views -----------------------------------------------------------------------------------------------
    @property
    def reward_model(self) -> RewardModel:
        """The current task's :class:`RewardModel`."""
        return self._reward

    @property
    def active_mask(self) -> np.ndarray:
        """``(W, D)`` bool, the slots that fly in the current episodes (the last observations')."""
        return self.world.drone_mask

    @property
    def obs(self) -> np.ndarray:
        """``(W, D, obs_size)`` float32, the current observations (not a copy)."""
        return self._obs

    @property
    def action_buffer(self) -> np.ndarray:
        """``(W, D, B, 2)`` the drones' last ``B`` actions, newest first (not a copy)."""
        return self._action_buffer

    # -- lifecycle -------------------------------------------------------------------------------------------
    def seed(self, seed: int) -> None:
        """Restart the scenario sequence of every world from ``seed`` (takes effect at the next reset)."""
        if seed < 0:
            raise ValueError(f"seed={seed} is out of range: allowed a non-negative integer")
        self.world.seed = int(seed)
        self.world.episodes_started[:] = 0

    def draw_drone_counts(self, scenario_ids: np.ndarray) -> np.ndarray:
        """Drone counts ``(k,)`` for the scenarios, uniform in the task's ``[drones.min, drones.max]``, each a
        function of ``(seed, scenario id)`` alone."""
        lo, hi = self._task.drones.min, self._task.drones.max
        return np.array(
            [
                np.random.Generator(
                    np.random.PCG64(
                        np.random.SeedSequence([self.world.seed, _DRONE_COUNT_STREAM], spawn_key=(int(s),))
                    )
                ).integers(lo, hi + 1)
                for s in scenario_ids
            ],
            dtype=np.int64,
        )

    def reset(
        self,
        worlds: np.ndarray | None = None,
        scenario_ids: np.ndarray | None = None,
        drone_counts: np.ndarray | int | None = None,
    ) -> np.ndarray:
        """Start new episodes in ``worlds`` (default all) and return every world's observation.

        :param worlds: ``(k,)`` world indices, default all.
        :param scenario_ids: ``(k,)`` scenarios to play; default world ``w``'s next training one,
            ``2**32 + e * W + w`` (with ``W`` the total worlds and ``w`` the global index, for a shard).
        :param drone_counts: force the drone count (int or ``(k,)``), e.g. for evaluation; default drawn from
            the task's range per scenario (:meth:`draw_drone_counts`).

        :return: ``(W, D, obs_size)`` float32, the current observations (not a copy).
        """
        w = self.world
        idx = np.arange(self.n_worlds) if worlds is None else np.asarray(worlds, dtype=np.int64).reshape(-1)
        if idx.size == 0:
            return self._obs
        if scenario_ids is None:
            ids = training_ids(w.episodes_started[idx], self.world_offset + idx, self.total_worlds)
        else:
            ids = np.asarray(scenario_ids, dtype=np.int64).reshape(-1)
        counts = self.draw_drone_counts(ids) if drone_counts is None else drone_counts
        w.reset(idx, ids, counts)
        self._start(idx)
        return self._obs

    def reset_scene(
        self,
        drone_xy: np.ndarray,
        drone_mask: np.ndarray,
        cattle_xy: np.ndarray,
        worlds: np.ndarray | None = None,
    ) -> np.ndarray:
        """Start episodes from a given scene (tests, scripted evaluations) instead of a sampled scenario.

        :param drone_xy: ``(k, D, 2)`` drone positions, m (ignored in slots the mask leaves out).
        :param drone_mask: ``(k, D)`` bool, the drones that fly; they must fill slots ``0 .. count - 1``.
        :param cattle_xy: ``(k, n, 2)`` cow positions, m (cows start at rest).
        :param worlds: ``(k,)`` world indices, default all.

        :return: ``(W, D, obs_size)`` float32, the current observations (not a copy).
        """
        idx = np.arange(self.n_worlds) if worlds is None else np.asarray(worlds, dtype=np.int64).reshape(-1)
        mask = np.asarray(drone_mask, dtype=bool).reshape(idx.size, self.n_slots)
        count = mask.sum(1)
        if not (mask == (np.arange(self.n_slots)[None] < count[:, None])).all():
            raise ValueError("drone_mask must fill slots 0 .. count - 1 of each world")
        if (count < 1).any():
            raise ValueError("every world needs at least one drone")
        w = self.world
        w.drones.reset(idx, np.asarray(drone_xy, dtype=float).reshape(idx.size, self.n_slots, 2), mask)
        w.reset_cattle(idx, cattle_xy)
        w.steps[idx] = 0
        self._start(idx)
        return self._obs

    def _start(self, idx: np.ndarray) -> None:
        """Clear the episode state of the worlds ``idx`` and write their first observations."""
        self._started = True
        self._action_buffer[idx] = 0.0
        self._spacing_held[idx] = 0.0
        geo, own, mask = self._measure(idx)
        self._previous_centroid_distance[idx] = geo.centroid_distance
        if self.world.has_goal:
            self._previous_goal_distance[idx] = self._goal_distance(geo.herd_centroid, idx)
        obs = np.empty((idx.size, self.n_slots, self.obs_size), dtype=np.float32)
        self._builder.write(obs, own, geo, self._action_buffer[idx], mask, goal_dxy=self._goal_dxy(idx))
        self._obs[idx] = obs

    def _measure(self, idx: np.ndarray | None) -> tuple[Geometry, np.ndarray, np.ndarray]:
        """Geometry, own state ``(k, D, 10)`` and mask ``(k, D)`` of the worlds ``idx`` (None: all)."""
        w = self.world
        pos, mask, cows, own = w.drone_pos, w.drone_mask, w.cattle_pos, w.own_state()
        if idx is not None:
            pos, mask, cows, own = pos[idx], mask[idx], cows[idx], own[idx]
        return geometry(pos, mask, cows, self._k_drones, self._k_cows), own, mask

    def _goal_dxy(self, idx: np.ndarray | None) -> np.ndarray | None:
        """``(k, D, 2)`` each drone's vector to its world's goal paddock centre, m, for the observation's
        ``goal_xy`` (``obs.goal``); None without it."""
        if not self.config.obs.goal:
            return None
        w = self.world
        centre, pos = (w.goal_centre, w.drone_pos) if idx is None else (w.goal_centre[idx], w.drone_pos[idx])
        return centre[:, None, :] - pos

    def _goal_distance(self, herd_centroid: np.ndarray, idx: np.ndarray | None = None) -> np.ndarray:
        """``(k,)`` the herd centroids' ``(k, 2)`` distances to their worlds' goal paddock centres, m."""
        centre = self.world.goal_centre if idx is None else self.world.goal_centre[idx]
        rel = herd_centroid - centre
        return np.sqrt((rel * rel).sum(-1))

    # -- stepping --------------------------------------------------------------------------------------------
    def command(self, actions: np.ndarray) -> np.ndarray:
        """The action mapping: ``(W, D, 2)`` actions -> clipped actions (on the unit disc), as buffered.

        ``v_cmd = env.drone.max_speed * command(actions)``; padded slots get 0.
        """
        a = np.asarray(actions, dtype=float)
        if a.size != self.n_worlds * self.n_slots * 2:
            raise ValueError(
                f"actions of shape {a.shape}: expected (W, D, 2) = ({self.n_worlds}, {self.n_slots}, 2)"
            )
        a = a.reshape(self.n_worlds, self.n_slots, 2)
        if not np.isfinite(a).all():
            raise ValueError("actions contain NaN or inf: allowed finite values in [-1, 1]")
        a = np.clip(a, -1.0, 1.0)
        norm = np.sqrt(a[..., 0] * a[..., 0] + a[..., 1] * a[..., 1])
        a *= (self.world.drone_mask / np.maximum(norm, 1.0))[..., None]
        return a

    def step(self, actions: np.ndarray) -> StepResult:
        """Advance every world one control period under ``actions``.

        :param actions: ``(W, D, 2)`` (or ``(W * D, 2)``) in [-1, 1]; padded slots are ignored.
        """
        if not self._started:
            raise RuntimeError("step() before reset(): call reset() to start the episodes")
        w = self.world
        task = self._task
        a = self.command(actions)
        if self._buffer_steps:
            self._action_buffer[:, :, 1:] = self._action_buffer[:, :, :-1]
            self._action_buffer[:, :, 0] = a
        w.step(a * self.config.world.env.drone.max_speed)

        geo, own, mask = self._measure(None)
        endings = failure_conditions(
            geo.neighbour_distance[..., 0],
            mask,
            geo.centroid_distance,
            own[..., 0],
            self.config.world.env.drone.altitude,
            task.termination,
        )
        failed = np.logical_or.reduce([endings[name] for name in FAILURES])
        termination = task.termination
        # The enclosure (a winding number per cow) only where this step reads it: an effectiveness success
        # test or the enclosure term. A success ending of another test (task=drive's paddock) pays its
        # bonuses from it too, taken below only on the steps where some episode ends that way.
        effectiveness = None
        if termination.success_effectiveness is not None or self._reward.needs_enclosure:
            effectiveness = metrics.effectiveness(w.drone_pos, w.cattle_pos, mask)
        if termination.success_spacing_tolerance is not None:
            closest = np.where(mask, geo.neighbour_distance[..., 0], np.inf).min(-1)
            d_star = self._reward.desired_spacing(w.drone_pos, w.cattle_pos, mask)
            within = spacing_within(closest, d_star, termination)
            self._spacing_held = np.where(within, self._spacing_held + self.config.world.env.dt, 0.0)
        goal_fraction = goal_distance = None
        if w.has_goal:  # metrics.goal_fraction and _goal_distance in one compiled pass (the same bits)
            goal_fraction, goal_distance = _kernel().goal_metrics(
                np.ascontiguousarray(w.cattle_pos, dtype=float),
                w.goal_centre,
                float(w.goal_radius),
                geo.herd_centroid,
            )
        endings["success"] = (
            success_condition(
                effectiveness, geo.centroid_distance, termination, self._spacing_held, goal_fraction
            )
            & ~failed
        )
        terminated = failed | endings["success"]
        truncated = (w.steps >= self.max_steps) & ~terminated
        endings["time_limit"] = truncated
        endings = {name: endings[name] for name in ENDINGS}

        bonus = task.reward.terminal
        bonus_centroid = np.zeros(self.n_worlds)
        bonus_herding = np.zeros(self.n_worlds)
        bonus_success = np.zeros(self.n_worlds)
        ended_well = (terminated | truncated) & ~failed if bonus.on_time_limit else endings["success"]
        due = np.flatnonzero(ended_well)
        won = np.flatnonzero(endings["success"])
        if effectiveness is None and success_enabled(termination) and (due.size or won.size):
            # Every world's, as the bonuses below always read it under a success test (the same bits).
            effectiveness = metrics.effectiveness(w.drone_pos, w.cattle_pos, mask)
        if due.size:
            if effectiveness is None:
                fraction = metrics.enclosed(w.drone_pos[due], w.cattle_pos[due], mask[due]).mean(-1)
            else:
                fraction = effectiveness[due] / 100.0
            bonus_centroid[due], bonus_herding[due] = terminal_bonus(
                geo.centroid_distance[due], fraction, bonus
            )
        if won.size and (bonus.success_bonus or bonus.effectiveness_bonus):
            percent = (
                effectiveness[won]
                if effectiveness is not None
                else metrics.effectiveness(w.drone_pos[won], w.cattle_pos[won], mask[won])
            )
            bonus_success[won] = success_bonus(percent, termination.success_effectiveness is not None, bonus)
        rewards = self._reward.compute(
            mask=mask,
            neighbour_distance=geo.neighbour_distance,
            neighbour_valid=geo.neighbour_valid,
            cow_distance=geo.cow_distance,
            centroid_distance=geo.centroid_distance,
            previous_centroid_distance=self._previous_centroid_distance,
            bonus_centroid=bonus_centroid,
            bonus_herding=bonus_herding,
            failed=failed,
            time_limit=truncated,
            bonus_success=bonus_success,
            drone_xy=w.drone_pos,
            cattle_xy=w.cattle_pos,
            herd_centroid=geo.herd_centroid,
            enclosed_fraction=None if effectiveness is None else effectiveness / 100.0,
            shield_changed=w.shield_report.changed,
            shield_change=w.shield_report.change / self.config.world.env.drone.max_speed,
            goal_distance=goal_distance,
            previous_goal_distance=self._previous_goal_distance if w.has_goal else None,
            goal_fraction=goal_fraction,
        )
        self._previous_centroid_distance = geo.centroid_distance.copy()
        if goal_distance is not None:
            self._previous_goal_distance = goal_distance
        self._builder.write(self._obs, own, geo, self._action_buffer, mask, goal_dxy=self._goal_dxy(None))
        return StepResult(
            obs=self._obs,
            reward=rewards.total.astype(np.float32),
            terms=rewards.terms,
            terminated=terminated,
            truncated=truncated,
            endings=endings,
            mask=mask.copy(),
            centroid_distance=geo.centroid_distance,
            shield=w.shield_report,
        )

    def observe(self) -> np.ndarray:
        """Recompute every world's observation from the world's current state; ``(W, D, obs_size)``."""
        geo, own, mask = self._measure(None)
        self._builder.write(self._obs, own, geo, self._action_buffer, mask, goal_dxy=self._goal_dxy(None))
        return self._obs

    def global_state(self, worlds: np.ndarray | None = None) -> np.ndarray:
        """The critic's global state ``(k, state_size)`` float32 of ``worlds`` (default all)."""
        w = self.world
        idx = slice(None) if worlds is None else np.asarray(worlds, dtype=np.int64).reshape(-1)
        steps = w.steps[idx]
        out = np.empty((len(steps), self.state_size), dtype=np.float32)
        write_global_state(
            out,
            self.state_layout,
            self.config.world,
            self.config.obs,
            drone_pos=w.drone_pos[idx],
            drone_vel=w.drone_vel[idx],
            drone_mask=w.drone_mask[idx],
            cattle_pos=w.cattle_pos[idx],
            cattle_vel=w.cattle_vel[idx],
            time_left=np.clip(1.0 - steps / self.max_steps, 0.0, 1.0),
            success_hold=(
                hold_progress(self._spacing_held[idx], self._task.termination)
                if self.config.obs.critic_clocks
                else None
            ),
            goal_centre=w.goal_centre[idx] if self.config.obs.goal else None,
        )
        return out

    def close(self) -> None:
        self.world.close()
