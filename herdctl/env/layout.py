"""Observation and global-state layouts: which slice of the vector holds what, and how it is normalised.

The actor's observation is paper eq. (8), plus one 0/1 flag per neighbour slot (and, optionally, the
neighbours' relative velocities)::

    obs_length = own_state (10) + neighbour_drones x 2 [+ neighbour_drones flags]
               [+ neighbour_drones x 2 relative velocities (obs.neighbour_velocity)]
               + nearby_cattle x 2 + action_buffer_size x 2 [+ 1 active flag]

The environment writes its arrays through these slices, so the layout printed by ``herdctl env describe``
is the layout the policy sees. The global state for a centralised critic has a layout of its own and is
never part of the observation.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np

from herdctl.config.schema import WorldConfig
from herdctl.env.config import HerdingEnvConfig, ObservationConfig
from herdctl.world.drones import OWN_STATE_FIELDS


@dataclass(frozen=True)
class Slice:
    """One named block of a flat vector.

    :param name: identifier, e.g. ``"neighbour_xy"``.
    :param offset: first index.
    :param length: number of values.
    :param normalisation: how raw values map to the stored ones (units included).
    :param description: what the values are, in order.
    """

    name: str
    offset: int
    length: int
    normalisation: str
    description: str

    @property
    def stop(self) -> int:
        return self.offset + self.length

    @property
    def index(self) -> slice:
        """The Python slice of this block, for ``vector[..., block.index]``."""
        return slice(self.offset, self.stop)

    def of(self, vector: np.ndarray) -> np.ndarray:
        """This block of ``vector`` (``(..., size)`` -> ``(..., length)``), a view."""
        return vector[..., self.offset : self.stop]


@dataclass(frozen=True)
class Layout:
    """An ordered, gap-free sequence of :class:`Slice` covering ``size`` values."""

    title: str
    slices: tuple[Slice, ...]

    @property
    def size(self) -> int:
        return self.slices[-1].stop if self.slices else 0

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(s.name for s in self.slices)

    def __getitem__(self, name: str) -> Slice:
        for s in self.slices:
            if s.name == name:
                return s
        raise KeyError(f"no slice {name!r} in the {self.title}: it has {', '.join(self.names)}")

    def __contains__(self, name: str) -> bool:
        return name in self.names

    def __iter__(self) -> Iterator[Slice]:
        return iter(self.slices)


def _build(title: str, blocks: list[tuple[str, int, str, str]]) -> Layout:
    slices: list[Slice] = []
    offset = 0
    for name, length, normalisation, description in blocks:
        if length == 0:
            continue
        slices.append(Slice(name, offset, length, normalisation, description))
        offset += length
    return Layout(title, tuple(slices))


def observation_layout(obs: ObservationConfig, world: WorldConfig) -> Layout:
    """The actor's observation layout, paper eq. (8), for one drone."""
    k = obs.neighbour_drones
    m = obs.cattle_slots(world)
    b = obs.action_buffer_steps(world)
    dt = 1.0 / world.env.control_hz
    vmax = world.env.drone.max_speed
    alt = world.env.drone.altitude
    return _build(
        "observation",
        [
            (
                "own_state",
                len(OWN_STATE_FIELDS),
                f"altitude: (z - {alt:g} m) / {alt:g} m; angles / {obs.angle_scale:.4g} rad; "
                f"velocity / {vmax:g} m/s; rates / {obs.rate_scale:g} rad/s; clipped to [-1, 1]",
                "own state (paper section 3.6): " + ", ".join(OWN_STATE_FIELDS),
            ),
            (
                "neighbour_xy",
                2 * k,
                f"(x, y) / {obs.drone_range:g} m, clipped to the unit disc; 0 when absent",
                f"the {k} nearest other drones, nearest first, (x, y) relative to this drone",
            ),
            (
                "neighbour_flag" if obs.neighbour_flags else "",
                k if obs.neighbour_flags else 0,
                "1 present, 0 absent",
                f"whether each of the {k} neighbour slots holds a drone",
            ),
            (
                "neighbour_velocity" if obs.neighbour_velocity else "",
                2 * k if obs.neighbour_velocity else 0,
                f"(v_x, v_y) / {2 * vmax:g} m/s; 0 when absent",
                f"the {k} nearest drones' velocities relative to this drone (herdctl, not in eq. 8)",
            ),
            (
                "cattle_xy",
                2 * m,
                f"(x, y) / {obs.cattle_range:g} m, clipped to the unit disc",
                f"the {m} nearest cows, nearest first, (x, y) relative to this drone",
            ),
            (
                "goal_xy" if obs.goal else "",
                2 if obs.goal else 0,
                f"(x, y) / {obs.cattle_range:g} m, clipped to the unit disc",
                "the goal paddock's centre, (x, y) relative to this drone (herdctl, task=drive: obs.goal)",
            ),
            (
                "action_buffer",
                2 * b,
                "actions as taken, in [-1, 1]; 0 before the episode's first step",
                f"this drone's last {b} actions ({b * dt:.3g} s), newest first, (a_x, a_y) each",
            ),
            (
                "active" if obs.active_flag else "",
                1 if obs.active_flag else 0,
                "1 flies, 0 padded",
                "whether this slot holds a flying drone (a padded slot's observation is all zero)",
            ),
        ],
    )


def state_layout(world: WorldConfig, obs: ObservationConfig) -> Layout:
    """The global state of one world for a centralised critic: every drone slot and cow, the drones'
    centroid, with ``obs.goal`` the goal paddock's centre, the fraction of the episode's time left and, with
    ``obs.critic_clocks``, the spacing success
    test's hold progress (:func:`herdctl.env.terminations.hold_progress`), last."""
    d = world.drones.max
    n = world.env.cattle.count
    rng = obs.state_range
    return _build(
        "global state",
        [
            (
                "drone_xy",
                2 * d,
                f"(x, y) / {rng:g} m, clipped to the unit disc; 0 in padded slots",
                f"all {d} drone slots, (x, y) relative to the herd centroid",
            ),
            (
                "drone_velocity",
                2 * d,
                f"/ {world.env.drone.max_speed:g} m/s, clipped; 0 in padded slots",
                f"all {d} drone slots, planar velocity",
            ),
            ("drone_active", d, "1 flies, 0 padded", f"mask of the {d} drone slots"),
            (
                "cattle_xy",
                2 * n,
                f"(x, y) / {rng:g} m, clipped to the unit disc",
                f"all {n} cows, (x, y) relative to the herd centroid",
            ),
            (
                "cattle_velocity",
                2 * n,
                f"/ {world.env.cattle.max_speed:g} m/s, clipped",
                f"all {n} cows, planar velocity",
            ),
            (
                "drone_centroid",
                2,
                f"(x, y) / {rng:g} m, clipped to the unit disc",
                "the drones' centroid relative to the herd centroid",
            ),
            (
                "goal_xy" if obs.goal else "",
                2 if obs.goal else 0,
                f"(x, y) / {rng:g} m, clipped to the unit disc",
                "the goal paddock's centre relative to the herd centroid (herdctl, task=drive: obs.goal)",
            ),
            ("time_left", 1, "1 at reset, 0 at the time limit", "fraction of the episode's time left"),
            (
                "success_hold" if obs.critic_clocks else "",
                1 if obs.critic_clocks else 0,
                "s held / termination.success_spacing_hold, clipped to [0, 1]; 0 without a spacing test",
                "the spacing success test's hold so far (herdctl departure, issue 13: obs.critic_clocks)",
            ),
        ],
    )


def concatenate(title: str, first: Layout, second: Layout, prefix: str) -> Layout:
    """``first`` then ``second`` (its slices renamed ``prefix + name`` and shifted) as one layout."""
    shifted = tuple(
        Slice(prefix + s.name, first.size + s.offset, s.length, s.normalisation, s.description)
        for s in second
    )
    return Layout(title, first.slices + shifted)


def layout_table(layout: Layout):
    """A rich table of ``layout``: name, offset, length, normalisation, contents."""
    from rich.table import Table

    table = Table(title=f"{layout.title} ({layout.size} values)", title_justify="left")
    table.add_column("name", style="bold")
    table.add_column("offset", justify="right")
    table.add_column("length", justify="right")
    table.add_column("normalisation")
    table.add_column("contents")
    for s in layout:
        table.add_row(s.name, str(s.offset), str(s.length), s.normalisation, s.description)
    return table


def describe(config: HerdingEnvConfig) -> list:
    """What ``herdctl env describe`` prints: the observation and global-state tables of ``config``."""
    from rich.text import Text

    obs = observation_layout(config.obs, config.world)
    state = state_layout(config.world, config.obs)
    k = config.obs.neighbour_drones
    m = config.obs.cattle_slots(config.world)
    b = config.obs.action_buffer_steps(config.world)
    flags = (
        (k if config.obs.neighbour_flags else 0)
        + (2 * k if config.obs.neighbour_velocity else 0)
        + (1 if config.obs.active_flag else 0)
    )
    eq8 = len(OWN_STATE_FIELDS) + 2 * k + 2 * m + 2 * b
    summary = Text(
        f"paper eq. (8): {len(OWN_STATE_FIELDS)} + {k} x 2 + {m} x 2 + {b} x 2 = {eq8}"
        + (f", + {flags} herdctl values = {obs.size}" if flags else "")
        + f"; action: 2 values in [-1, 1], x {config.world.env.drone.max_speed:g} m/s"
        + f"; drone slots: {config.world.drones.max}"
    )
    return [layout_table(obs), summary, layout_table(state)]
