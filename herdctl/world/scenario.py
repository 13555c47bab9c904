"""Seeded episode scenarios with the paper's spawn distribution (docs/facts.md section 2).

A scenario is a function of ``(seed, scenario_id)`` alone: the herd, the drone spawn points and the drawn
drone count each come from their own child of ``SeedSequence(seed, spawn_key=(scenario_id,))``. So the same
id gives the same herd whatever drone count an evaluation forces, and results pair up episode by episode.
A fourth child, :func:`cattle_stream`, seeds the herd's own random terms (grazing noise, a drifting
consensus point, which cows lag; :mod:`herdctl.world.cattle`), so they too follow the scenario alone.

**Splits.** Scenario ids fall into disjoint ranges, :data:`SPLITS`: ``dev`` (ids ``0 ..``, the evaluation
scenarios every result so far was measured and tuned on), ``test`` (held out for published tables) and
``train`` (every episode a training run plays, from ``2**32``). A scenario is the pair (seed, id), so
whatever seeds a user gives training and evaluation, a training episode can never be a dev or test
episode, nor a dev episode a test one: their ids differ. :func:`split_ids` hands out the ids of a split and
refuses a request that does not fit in it.

Drones spawn either at random in a box at the origin (``env.scenario.drone_spawn=box``, herdctl's) or on
the authors' grid (``grid``: rows 1.75 m apart from the origin, :func:`drone_grid`), which depends on the
drone count alone. The herd's centre is drawn 8-13 m from the origin (``env.scenario.herd_origin=origin``,
the authors' ``utils/cattle_spawn.py``); a grid of 10-12 drones is centred 4-5 m from the origin, so some
such episodes start with the herd farther from the drones than ``termination.centroid_distance`` and end at
their first step. ``herd_origin=drones`` measures the same draw from the flying drones' spawn centroid
instead: the herd keeps its shape and moves with the centroid, which for the grid depends on the drone
count, so episodes still pair up across drone counts by id, the herd in another place.

Sampling uses only uniform draws, comparisons, products and square roots (all exactly rounded in IEEE
arithmetic, no trigonometry), so a seed gives the same arrays bit for bit on every machine.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from herdctl.config.schema import WorldConfig
from herdctl.errors import ConfigError

_CANDIDATES = 64  # points drawn at once per placement attempt
_ATTEMPTS = 200  # attempts before a placement is restarted from scratch
# Children of SeedSequence(seed, spawn_key=(scenario_id,)): 0 herd, 1 drone spawn, 2 drone count (all three
# drawn by sample_scenarios), 3 the herd's own random terms (cattle_stream).
_CATTLE_CHILD = 3


@dataclass(frozen=True)
class SplitRange:
    """The scenario ids ``start .. stop - 1`` of one split (of every seed)."""

    name: str
    start: int
    stop: int

    @property
    def size(self) -> int:
        return self.stop - self.start

    def __contains__(self, scenario_id: object) -> bool:
        return isinstance(scenario_id, (int, np.integer)) and self.start <= int(scenario_id) < self.stop


# The scenario-id ranges of the splits. Fixed here, not in config, so that no override can make two overlap.
SPLITS: dict[str, SplitRange] = {
    "dev": SplitRange("dev", 0, 1_000_000),  # today's evaluation scenarios: tune on these
    "test": SplitRange("test", 1_000_000, 2_000_000),  # held out: published tables only
    "train": SplitRange("train", 2**32, 2**62),  # training episodes, e * worlds + world from 2**32
}
EVAL_SPLITS: tuple[str, ...] = ("dev", "test")


def _check_disjoint(splits: dict[str, SplitRange]) -> None:
    ordered = sorted(splits.values(), key=lambda r: r.start)
    for r in ordered:
        if not 0 <= r.start < r.stop:
            raise AssertionError(f"split {r.name} has an empty or negative id range {r.start}..{r.stop}")
    for a, b in zip(ordered, ordered[1:], strict=False):
        if a.stop > b.start:
            raise AssertionError(f"splits {a.name} and {b.name} overlap at scenario id {b.start}")


_check_disjoint(SPLITS)


def split_ids(split: str, count: int, first: int = 0) -> np.ndarray:
    """Scenario ids ``(count,)`` of episodes ``first .. first + count - 1`` of ``split`` (from its start).

    :raises ConfigError: for an unknown split, or when the ids asked for run past the split's range.
    """
    if split not in SPLITS:
        raise ConfigError(f"split={split!r} is unknown: allowed {', '.join(SPLITS)}")
    r = SPLITS[split]
    if first < 0 or count < 0 or first + count > r.size:
        raise ConfigError(
            f"{count} episodes from episode {first} of the {split} split are out of range: allowed at most "
            f"{r.size:,} (its scenario ids {r.start:,}..{r.stop - 1:,})"
        )
    return np.arange(r.start + first, r.start + first + count, dtype=np.int64)


def training_ids(episodes_started: np.ndarray, world_index: np.ndarray, total_worlds: int) -> np.ndarray:
    """The training split's ids of the next episodes of worlds ``world_index`` (global indices in an
    environment of ``total_worlds``): ``train.start + episodes_started * total_worlds + world_index``, each
    world's own sequence, the same however the worlds are sharded (:mod:`herdctl.env.shards`)."""
    r = SPLITS["train"]
    ids = r.start + np.asarray(episodes_started, dtype=np.int64) * total_worlds + np.asarray(world_index)
    if ids.size and int(ids.max()) >= r.stop:
        raise ConfigError(f"training scenario id {int(ids.max())} is past the train split's end {r.stop}")
    return ids


def cattle_stream(seed: int, scenario_id: int) -> np.random.SeedSequence:
    """The seed of scenario ``scenario_id``'s own cattle randomness (grazing noise, consensus drift,
    laggards): a child of the scenario's seed sequence that :func:`sample_scenarios` does not use."""
    return np.random.SeedSequence(seed, spawn_key=(int(scenario_id), _CATTLE_CHILD))


_ONE_BATCH_MAX = 100  # herds up to this size are placed one batch at a time (faster for few points)
_MAX_BLOCK = 256  # batches judged at once at most (their chosen points are compared pairwise)
_COLUMN_CHUNKS = ((0, 1), (1, 4), (4, 16), (16, _CANDIDATES))  # candidates judged together, in order


@dataclass(frozen=True)
class Scenario:
    """Initial conditions of ``k`` episodes.

    :param cattle_xy: cow positions ``(k, n, 2)``, m.
    :param drone_xy: spawn positions of every drone slot ``(k, D, 2)``, m; slots past ``drone_count`` unused.
    :param drone_count: drones that fly ``(k,)``.
    :param herd_centre: ``(k, 2)``, m.
    """

    cattle_xy: np.ndarray
    drone_xy: np.ndarray
    drone_count: np.ndarray
    herd_centre: np.ndarray

    @property
    def drone_mask(self) -> np.ndarray:
        """``(k, D)`` bool, True for the slots that fly."""
        return np.arange(self.drone_xy.shape[1])[None, :] < self.drone_count[:, None]


def spawn_half_width(requested: float, count: int, separation: float) -> float:
    """Half-width of the spawn square, grown when ``count`` points at ``separation`` cannot fit.

    Random sequential placement jams near 1.44 separation^2 of area per point (the 0.547 jamming coverage
    of discs of diameter ``separation``); the square, widened by the half-separation margin its edge points
    have, is grown to 1.8 separation^2 per point when needed. The paper's 16 cows keep their +-2 m; 200 cows
    get +-7.2 m.
    """
    needed = 0.5 * separation * (math.sqrt(1.8 * count) - 1.0)
    return max(requested, needed)


def _place(rng: np.random.Generator, count: int, half_width: float, separation: float) -> np.ndarray:
    """``count`` points uniform in ``[-half_width, half_width]^2``, pairwise at least ``separation`` apart.

    Random sequential placement: batch after batch of ``_CANDIDATES`` uniform candidates, the first candidate
    of a batch that keeps ``separation`` from every point placed so far is placed; after
    ``_ATTEMPTS * count`` batches without completing, the placement restarts from the same stream.

    Herds of up to ``_ONE_BATCH_MAX`` points take one batch at a time, each candidate compared with every
    placed point. Bigger ones are placed by :func:`_place_blocks`: the same draws, comparisons and decisions,
    so the same points bit for bit, but many batches judged at once against a grid of the placed points,
    so that a batch costs the same whatever the herd's size (one batch at a time was ``O(count^2)`` work
    in ``count`` Python iterations: 2,000 cows took 24 s).
    """
    sep2 = separation * separation
    while True:
        if count <= _ONE_BATCH_MAX:
            points = _place_one_batch_at_a_time(rng, count, half_width, sep2)
        else:
            points = _place_blocks(rng, count, half_width, sep2, _SpawnGrid(half_width, separation, count))
        if points is not None:
            return points
        # Jammed: start this placement again from the same stream (still deterministic).


def drone_grid(count: int, spacing: float) -> np.ndarray:
    """The authors' drone spawn grid, ``(count, 2)`` m (``BaseAviary.initialize_drone_positions``).

    Up to 4 drones stand in one row along +x from the origin, ``spacing`` apart; more stand in two rows,
    ``count // 2`` at ``y = 0`` and the rest at ``y = spacing``, each row starting at ``x = 0``.
    """
    if count <= 4:
        xs, ys = np.arange(count), np.zeros(count)
    else:
        first = count // 2
        xs = np.concatenate([np.arange(first), np.arange(count - first)])
        ys = np.concatenate([np.zeros(first), np.ones(count - first)])
    return np.stack([xs, ys], axis=-1) * spacing


def _place_one_batch_at_a_time(
    rng: np.random.Generator, count: int, half_width: float, sep2: float
) -> np.ndarray | None:
    """One placement attempt of :func:`_place`, batch by batch: the points ``(count, 2)``, or None."""
    points = np.empty((count, 2))
    placed = 0
    for _ in range(_ATTEMPTS * count):
        candidates = rng.uniform(-half_width, half_width, size=(_CANDIDATES, 2))
        if placed:
            d = candidates[:, None, :] - points[None, :placed, :]
            ok = ((d * d).sum(-1) >= sep2).all(axis=1)
        else:
            ok = np.ones(_CANDIDATES, dtype=bool)
        hit = np.flatnonzero(ok)
        if hit.size:
            points[placed] = candidates[hit[0]]
            placed += 1
            if placed == count:
                return points
    return None


def _place_blocks(
    rng: np.random.Generator, count: int, half_width: float, sep2: float, grid: _SpawnGrid
) -> np.ndarray | None:
    """One placement attempt of :func:`_place`, many batches at once: the points ``(count, 2)``, or None.

    Batches are drawn in blocks (one ``uniform`` call fills them in the order single draws would). Within a
    block, each batch's first candidate clear of the points placed before the block is found at once
    (:meth:`_SpawnGrid.first_clear`); those of the leading batches are placed together, up to the first one
    within the separation of an earlier batch's choice in the same block, from which the rest of the block
    is judged again. The block grows while its batches do not conflict and shrinks when they do. The
    generator is left where one batch at a time would leave it.
    """
    # Zeros, not np.empty: _SpawnGrid.clear reads point 0 for the cells it then masks out, and garbage there
    # could overflow (a RuntimeWarning in every big-herd evaluation) though it never decides anything.
    points = np.zeros((count, 2))
    placed = 0
    budget = _ATTEMPTS * count
    block = 1
    while budget > 0:
        size = min(block, budget)
        before = rng.bit_generator.state
        pool = rng.uniform(-half_width, half_width, size=(size, _CANDIDATES, 2))
        pos = 0
        conflict = False
        while pos < size:
            choice = grid.first_clear(pool[pos:], points, sep2)  # (b,), -1: no candidate clear
            rows = np.flatnonzero(choice >= 0)
            if rows.size == 0:
                break
            chosen = pool[pos + rows, choice[rows]]
            good = _leading_without_conflict(chosen, sep2)
            take = min(good, count - placed)
            points[placed : placed + take] = chosen[:take]
            grid.add(chosen[:take], placed)
            placed += take
            if placed == count:
                _rewind(rng, before, pos + int(rows[take - 1]) + 1, half_width)
                return points
            if good == rows.size:
                break
            pos += int(rows[good])
            conflict = True
        budget -= size
        block = max(1, block // 2) if conflict else min(2 * block, _MAX_BLOCK)
    return None


def _leading_without_conflict(chosen: np.ndarray, sep2: float) -> int:
    """How many of the leading ``chosen`` points ``(r, 2)`` keep the separation from all earlier ones."""
    r = len(chosen)
    if r == 1:
        return 1
    dx = chosen[:, None, 0] - chosen[None, :, 0]
    dy = chosen[:, None, 1] - chosen[None, :, 1]
    close = np.tril(dx * dx + dy * dy < sep2, k=-1)  # [j, i]: j comes after i and is too close to it
    hit = np.flatnonzero(close.any(axis=1))
    return int(hit[0]) if hit.size else r


def _rewind(rng: np.random.Generator, state: dict, batches: int, half_width: float) -> None:
    """Put ``rng`` where drawing ``batches`` batches from ``state`` leaves it (as the one-batch loop does)."""
    bit_generator = rng.bit_generator
    bit_generator.state = state
    if isinstance(bit_generator, np.random.PCG64):
        bit_generator.advance(batches * _CANDIDATES * 2)  # one 64-bit output per uniform double
    else:
        rng.uniform(-half_width, half_width, size=(batches, _CANDIDATES, 2))


class _SpawnGrid:
    """Placed points by cell, cells a separation over sqrt(2) wide (a little less): a cell holds at most one
    point, a candidate in a filled cell is within the separation of its point, and any point within the
    separation of a candidate lies in the 5 x 5 cells around the candidate's, corners excepted.

    :param half_width: points lie in ``[-half_width, half_width]^2``.
    :param separation: the minimum distance between points.
    :param capacity: the points to place; index ``capacity`` marks an empty cell.
    """

    _RING = 2  # cells of margin around the square, so that every cell has its 5 x 5 neighbourhood
    # The 20 cells around a cell (5 x 5 less the corners, which lie farther than a separation, and itself).
    _AROUND = tuple((di, dj) for di in range(-2, 3) for dj in range(-2, 3) if 0 < di * di + dj * dj < 8)

    def __init__(self, half_width: float, separation: float, capacity: int) -> None:
        self.half_width = half_width
        self.cell = separation / math.sqrt(2.0) * (1.0 - 1e-9)  # a margin against rounding at the diagonal
        self.side = int(2.0 * half_width // self.cell) + 1
        self.empty = capacity
        self.slots = np.full((self.side + 2 * self._RING,) * 2, capacity, dtype=np.int64)

    def _cells(self, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        ij = np.floor((xy + self.half_width) / self.cell).astype(np.int64)
        np.clip(ij, 0, self.side - 1, out=ij)
        return ij[..., 0] + self._RING, ij[..., 1] + self._RING

    def add(self, xy: np.ndarray, first: int) -> None:
        """File the points ``xy`` ``(k, 2)`` (a separation apart) as indices ``first, first + 1, ...``."""
        i, j = self._cells(xy)
        self.slots[i, j] = first + np.arange(len(xy))

    def first_clear(self, batches: np.ndarray, points: np.ndarray, sep2: float) -> np.ndarray:
        """``(b,)`` the index of each batch's first candidate (``batches`` ``(b, c, 2)``) that keeps the
        separation from every filed point, -1 where none does. Candidates are judged a few columns at a
        time, only for the batches still without one: most batches are decided by their first few."""
        choice = np.full(len(batches), -1, dtype=np.int64)
        todo = np.arange(len(batches))
        for lo, hi in _COLUMN_CHUNKS:
            if todo.size == 0:
                break
            ok = self.clear(batches[todo, lo:hi], points, sep2)
            found = ok.any(axis=1)
            choice[todo[found]] = lo + ok[found].argmax(axis=1)
            todo = todo[~found]
        return choice

    def clear(self, candidates: np.ndarray, points: np.ndarray, sep2: float) -> np.ndarray:
        """``(...)`` bool: which candidates ``(..., 2)`` keep the separation from every filed point
        (``points`` holds the filed points at their indices)."""
        shape = candidates.shape[:-1]
        flat = candidates.reshape(-1, 2)
        i, j = self._cells(flat)
        ok = self.slots[i, j] == self.empty  # a filled cell's point is within the separation
        open_ = np.flatnonzero(ok)
        if open_.size:
            i, j, xy = i[open_], j[open_], flat[open_]
            near = np.stack([self.slots[i + di, j + dj] for di, dj in self._AROUND], axis=1)  # (k, 20)
            filed = near != self.empty
            index = np.where(filed, near, 0)
            dx = xy[:, 0, None] - points[index, 0]
            dy = xy[:, 1, None] - points[index, 1]
            ok[open_] = ((dx * dx + dy * dy >= sep2) | ~filed).all(axis=1)
        return ok.reshape(shape)


def unit_vector(rng: np.random.Generator) -> np.ndarray:
    """A uniform random bearing by rejection from the unit square (no trigonometry, see module doc)."""
    while True:
        v = rng.uniform(-1.0, 1.0, size=2)
        r2 = float(v @ v)
        if 1e-6 < r2 <= 1.0:
            return v / math.sqrt(r2)


def sample_scenarios(
    config: WorldConfig,
    seed: int,
    scenario_ids: np.ndarray,
    drone_counts: np.ndarray | int | None = None,
) -> Scenario:
    """Sample the scenarios ``scenario_ids`` of ``seed``.

    :param config: the world configuration (spawn distribution, herd size, drone count range).
    :param seed: the experiment seed (a non-negative integer).
    :param scenario_ids: ``(k,)`` non-negative integers; each id is one reproducible episode start.
    :param drone_counts: force the drone count (an int or ``(k,)``), e.g. for evaluation at 4, 6, ... drones;
        None draws it uniformly from ``[drones.min, drones.max]``.
    """
    if seed < 0:
        raise ConfigError(f"seed={seed} is out of range: allowed a non-negative integer")
    ids = np.asarray(scenario_ids, dtype=np.int64).reshape(-1)
    if (ids < 0).any():
        raise ConfigError(f"scenario ids must be non-negative, got {ids[ids < 0][0]}")
    sc = config.env.scenario
    n_cows = config.env.cattle.count
    n_slots = config.drones.max
    herd_half = spawn_half_width(sc.herd_half_width, n_cows, sc.cow_min_separation)
    drone_half = spawn_half_width(sc.drone_spawn_half_width, n_slots, sc.drone_min_separation)
    if drone_counts is not None:
        forced = np.broadcast_to(np.asarray(drone_counts, dtype=np.int64), ids.shape)
        bad = (forced < 3) | (forced > n_slots)
        if bad.any():
            raise ConfigError(
                f"drone count {int(forced[bad][0])} is out of range: allowed [3, drones.max={n_slots}]"
            )
    k = len(ids)
    cattle = np.empty((k, n_cows, 2))
    drones = np.empty((k, n_slots, 2))
    counts = np.empty(k, dtype=np.int64)
    centres = np.empty((k, 2))
    for row, sid in enumerate(ids):
        herd_rng, drone_rng, count_rng = (
            np.random.Generator(np.random.PCG64(s))
            for s in np.random.SeedSequence(seed, spawn_key=(int(sid),)).spawn(3)
        )
        distance = herd_rng.uniform(sc.herd_distance_min, sc.herd_distance_max)
        centres[row] = distance * unit_vector(herd_rng)
        cattle[row] = centres[row] + _place(herd_rng, n_cows, herd_half, sc.cow_min_separation)
        if sc.drone_spawn == "box":
            drones[row] = _place(drone_rng, n_slots, drone_half, sc.drone_min_separation)
        counts[row] = count_rng.integers(config.drones.min, config.drones.max + 1)
    if drone_counts is not None:
        counts = forced.copy()
    if sc.drone_spawn == "grid":  # the grid's rows depend on the drone count; unused slots stay at 0
        drones[:] = 0.0
        for row, count in enumerate(counts):
            drones[row, :count] = drone_grid(int(count), sc.drone_grid_spacing)
    if sc.herd_origin == "drones":
        # The herd's distance from the flying drones' centroid rather than the origin: the same draws,
        # the whole herd moved by that centroid, so no episode starts with its herd already "lost".
        flying = np.arange(n_slots)[None, :] < counts[:, None]
        offset = (drones * flying[..., None]).sum(1) / counts[:, None]
        centres += offset
        cattle += offset[:, None, :]
    _clear_spawn(cattle, centres, drones, counts, sc.spawn_clearance)
    return Scenario(cattle_xy=cattle, drone_xy=drones, drone_count=counts, herd_centre=centres)


_CLEARANCE_STEP = 0.25  # m: how far a herd too near the drones is moved at a time


def _clear_spawn(
    cattle: np.ndarray, centres: np.ndarray, drones: np.ndarray, counts: np.ndarray, clearance: float
) -> None:
    """Move (in place) every herd ``(k, n, 2)`` with a cow nearer than ``clearance`` to one of its flying
    drones (the first ``counts`` of ``drones (k, D, 2)``) straight out, away from those drones' centroid, in
    steps of :data:`_CLEARANCE_STEP`, until none is; ``centres (k, 2)`` move with their herds. No random draw
    is made, so a scenario that is clear keeps every value it had."""
    if clearance <= 0.0:
        return
    D = drones.shape[1]
    flying = np.arange(D)[None, :] < counts[:, None]  # (k, D)

    def gaps(rows: np.ndarray) -> np.ndarray:
        d = cattle[rows, :, None, :] - drones[rows, None, :, :]  # (r, n, D, 2)
        dist = np.sqrt((d * d).sum(-1))
        return np.where(flying[rows, None, :], dist, np.inf).min(axis=(1, 2))

    near = np.flatnonzero(gaps(np.arange(len(counts))) < clearance)
    if not near.size:
        return
    centroid = (drones[near] * flying[near, :, None]).sum(1) / counts[near, None]
    away = centres[near] - centroid
    norm = np.sqrt((away * away).sum(-1, keepdims=True))
    away = np.where(norm > 1e-9, away / np.maximum(norm, 1e-9), np.array([1.0, 0.0]))
    while near.size:
        shift = _CLEARANCE_STEP * away
        cattle[near] += shift[:, None, :]
        centres[near] += shift
        keep = gaps(near) < clearance
        near, away = near[keep], away[keep]
