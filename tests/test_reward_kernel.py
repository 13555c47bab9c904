"""The reward's compiled loops (:mod:`herdctl.env.reward_kernel`) against the NumPy reference,
:meth:`RewardModel.compute_numpy`, bit for bit, on random steps of every preset and variants of them."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from herdctl.config.defaults import preset_config
from herdctl.env import RewardConfig
from herdctl.env.reward_kernel import _row_sum
from herdctl.env.reward_model import TERM_NAMES, RewardModel

PRESETS = ("paper", "ring", "authors", "drive")


def _config(preset: str, **changes) -> RewardConfig:
    config = preset_config(RewardConfig, "reward", f"reward/{preset}")
    return dataclasses.replace(config, **changes)


def _every_weight(config: RewardConfig) -> RewardConfig:
    """``config`` with every term weighted (so that every optional term is computed)."""
    weights = {f.name: 0.5 + i for i, f in enumerate(dataclasses.fields(config.weights))}
    return dataclasses.replace(config, weights=dataclasses.replace(config.weights, **weights))


def _step(rng: np.random.Generator, worlds: int, slots: int, cows: int, k: int, full: bool) -> dict:
    """Random arguments of one step: padded slots, absent neighbours, coincident points, ended worlds."""
    count = rng.integers(1, slots + 1, worlds)
    count[0] = 1  # one drone: no neighbour at all
    mask = np.arange(slots)[None] < count[:, None]
    distance = np.sort(rng.uniform(0.0, 9.0, (worlds, slots, k)), axis=-1)
    distance[rng.random(distance.shape) < 0.1] = 0.0  # coincident drones
    others = np.minimum(count - 1, k)[:, None, None]
    valid = (np.arange(k)[None, None] < others) & mask[..., None]
    distance = np.where(valid, distance, np.inf)
    cow_distance = np.sort(rng.uniform(0.0, 4.0, (worlds, slots, 5)), axis=-1)
    cow_distance[..., 0][rng.random((worlds, slots)) < 0.2] = 0.0
    drone_xy = np.where(mask[..., None], rng.normal(0.0, 4.0, (worlds, slots, 2)), 0.0)
    cattle_xy = rng.normal(0.0, 2.0, (worlds, cows, 2))
    cattle_xy[:, 1] = cattle_xy[:, 0]  # two cows on top of each other
    args = dict(
        mask=mask,
        neighbour_distance=distance,
        neighbour_valid=valid,
        cow_distance=cow_distance,
        centroid_distance=rng.uniform(0.0, 10.0, worlds),
        previous_centroid_distance=rng.uniform(0.0, 10.0, worlds),
        bonus_centroid=rng.normal(size=worlds) * (rng.random(worlds) < 0.5),
        bonus_herding=rng.normal(size=worlds),
        failed=rng.random(worlds) < 0.3,
        drone_xy=drone_xy,
        cattle_xy=cattle_xy,
        herd_centroid=cattle_xy.mean(1),
        enclosed_fraction=rng.random(worlds),
        goal_distance=rng.uniform(0.0, 20.0, worlds),
        previous_goal_distance=rng.uniform(0.0, 20.0, worlds),
        goal_fraction=rng.random(worlds),
    )
    if full:  # the optional inputs the core always passes
        args.update(
            time_limit=rng.random(worlds) < 0.3,
            bonus_success=rng.normal(size=worlds),
            shield_changed=(rng.random((worlds, slots)) < 0.3) & mask,
            shield_change=rng.uniform(0.0, 1.5, (worlds, slots)),
        )
    return args


def _assert_same(model: RewardModel, args: dict) -> None:
    got = model.compute(**args)
    expected = model.compute_numpy(**args)
    assert list(got.terms) == list(TERM_NAMES) == list(expected.terms)
    for name in TERM_NAMES:
        assert got.terms[name].shape == expected.terms[name].shape, name
        # Bits, signs of zeros included (tobytes: -0.0 differs from 0.0).
        assert got.terms[name].tobytes() == expected.terms[name].tobytes(), name
    assert got.total.tobytes() == expected.total.tobytes()


@pytest.mark.parametrize("preset", PRESETS)
@pytest.mark.parametrize("every", [False, True], ids=["preset", "every-term"])
def test_compiled_terms_are_the_numpy_terms_bit_for_bit(preset: str, every: bool) -> None:
    rng = np.random.default_rng(sum(map(ord, preset)) + every)
    config = _config(preset)
    variants = [config, dataclasses.replace(config, normalise=not config.normalise)]
    variants.append(dataclasses.replace(config, team_average=not config.team_average))
    for variant in variants:
        model = RewardModel(
            _every_weight(variant) if every else variant, 0.06, max_drone_step=0.04, max_herd_step=0.01
        )
        for worlds, slots, k in ((1, 1, 1), (1, 24, 4), (3, 5, 4), (4, 12, 6), (2, 9, 9)):
            for full in (False, True):
                _assert_same(model, _step(rng, worlds, slots, 30, k, full))


def test_compiled_terms_with_more_neighbours_counted_than_kept_slots() -> None:
    # neighbours > D - 1: the geometry's padding columns (inf, never valid) are read as absent.
    config = _config("ring")
    dd = dataclasses.replace(config.drone_drone, neighbours=6)
    ring = dataclasses.replace(config.ring, spacing_neighbours=6)
    cattle = dataclasses.replace(config.drone_cattle, nearest_cows=3)
    model = RewardModel(
        _every_weight(dataclasses.replace(config, drone_drone=dd, ring=ring, drone_cattle=cattle)),
        0.06,
        max_herd_step=0.01,
    )
    rng = np.random.default_rng(3)
    for worlds, slots in ((1, 2), (2, 4), (3, 7)):
        _assert_same(model, _step(rng, worlds, slots, 12, 7, True))


@pytest.mark.parametrize("n", [0, 1, 2, 3, 7, 8, 9, 15, 16, 23, 24, 100, 128, 129, 200, 300])
def test_row_sum_adds_in_numpys_order(n: int) -> None:
    rng = np.random.default_rng(n)
    for _ in range(50):
        # Magnitudes over 16 decades: a different order would show in the last bits.
        row = rng.normal(size=n + 3) * 10.0 ** rng.integers(-8, 8, n + 3)
        assert _row_sum(row, 3, n) == row[3 : 3 + n].sum()
    zeros = np.full(n, -0.0)
    assert np.signbit(_row_sum(zeros, 0, n)) == np.signbit(zeros.sum())  # +0.0
