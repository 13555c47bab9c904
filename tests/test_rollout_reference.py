"""Seeded rollouts of the world plus environment against stored reference values (issue 16).

The compiled loops of the cattle step, the drones' geometry and the enclosure test
(:mod:`herdctl.world.step_kernel`, :func:`herdctl.metrics.enclosed`) must leave every trajectory as the
NumPy code before them left it. Each case below steps :class:`herdctl.env.HerdingEnvCore` from fixed
scenarios under a fixed sequence of random actions and compares what it gave with
``tests/data/rollout_reference.npz``, recorded at revision 3c9fbd0 (before the loops) by running this file
as a script against that revision's tree::

    git archive 3c9fbd0 | tar -x -C /tmp/base
    PYTHONPATH=/tmp/base python tests/test_rollout_reference.py --write

Two sizes: the paper's 16 cows x 8 drones and the issue's 200 cows x 24 drones, shield on, and the 200-cow
herd again as the panicking herd on the drive task (the push's nearest-drone pass and the goal terms).

Past ``dense_max_cows`` (64) 3c9fbd0 found the cow pairs with a KD-tree, whose order (scipy's traversal)
the lattice's sums followed; herdctl now orders them by cow index on both paths. So the 200-cow cases are
compared bit for bit with 3c9fbd0 run with ``dense_max_cows=1000`` (its every-pair test, in index order),
and within :data:`KD_TOLERANCE` with 3c9fbd0's default (over these 40 steps the cows differ by at most
1.3e-15 m and m/s, every observation and reward the same bits).

NumPy's transcendental functions (``exp``, ``arctan2``, ``log``) take SIMD paths chosen per CPU and NumPy
release, so the bits are those of the recording's NumPy and CPU features (stored beside them). Where both
match, every value is compared bit for bit; elsewhere (another CPU family, another NumPy) within
:data:`PORTABLE_TOLERANCE`, which rounding cannot break over 40 steps but a changed formula does.
"""

from __future__ import annotations

import hashlib
import sys
from pathlib import Path

import numpy as np
import pytest

from herdctl.config.hydra import compose
from herdctl.env import HerdingEnvCore
from herdctl.env.config import env_config

REFERENCE = Path(__file__).resolve().parent / "data" / "rollout_reference.npz"
STEPS = 40
SNAPSHOTS = (9, 19, 39)  # steps whose full state is kept
KD_TOLERANCE = 1e-12  # against 3c9fbd0's KD-tree order: m, m/s, reward units
PORTABLE_TOLERANCE = 1e-9  # where the NumPy release or the CPU's SIMD features differ from the recording's
# spawn_clearance=0: recorded before a herd that spawns within 1 m of a drone was moved out (its 200 cows do);
# the world's, the shield's and the reward's bits are what these cases pin, and the clearance is tested in
# test_scenario_spawn.py
BIG = [
    "env.cattle.count=200",
    "drones.min=24",
    "drones.max=24",
    "shield=full",
    "env.scenario.spawn_clearance=0",
]
CASES: dict[str, list[str]] = {
    "paper_16x8": ["env.cattle.count=16", "drones.min=8", "drones.max=8", "shield=full"],
    "big_200x24": BIG,
    # obs.goal=false: recorded before task=drive put the paddock in the observation (80eb5d0); the world's
    # and the reward's bits are what this case pins, and the goal slice is tested in test_drive.py
    "big_panic_drive": [*BIG, "env/cattle=panic", "task=drive", "reward=drive", "obs.goal=false"],
}
# What 3c9fbd0 ran to record each case (bit for bit): past 64 cows its every-pair test, in index order.
RECORDED: dict[str, list[str]] = {
    "paper_16x8": CASES["paper_16x8"],
    "big_200x24": [*CASES["big_200x24"], "env.cattle.dense_max_cows=1000"],
    "big_panic_drive": [*CASES["big_panic_drive"], "env.cattle.dense_max_cows=1000"],
    # 3c9fbd0's default, its KD-tree's order (within KD_TOLERANCE)
    "big_200x24_kd": CASES["big_200x24"],
    "big_panic_drive_kd": CASES["big_panic_drive"],
}


def rollout(overrides: list[str]) -> dict[str, np.ndarray]:
    """Two worlds from scenarios 3 and 8 under uniform random actions (seed 0).

    Kept whole: per step the rewards, terminations, every reward term's sum and the shield's changes; at
    :data:`SNAPSHOTS` the drones' positions and velocities and the first 16 cows'; the last step's
    observations of world 0's first 4 drones. ``digest``: the SHA-256 of every step's observations, reward
    terms and cows' positions and velocities, all of them (what the kept arrays leave out).
    """
    core = HerdingEnvCore(env_config(compose(overrides)), 2, seed=5)
    core.reset(scenario_ids=np.array([3, 8]), drone_counts=core.n_slots)
    rng = np.random.default_rng(0)
    out: dict[str, list[np.ndarray]] = {
        name: [] for name in ("reward", "terminated", "terms", "cattle", "drones", "shield")
    }
    digest = hashlib.sha256()
    for step in range(STEPS):
        result = core.step(rng.uniform(-1.0, 1.0, size=(2, core.n_slots, 2)))
        w = core.world
        out["reward"].append(result.reward)
        out["terminated"].append(result.terminated)
        out["terms"].append(np.array([v.sum() for v in result.terms.values()]))
        out["shield"].append(result.shield.change)
        for array in (result.obs, *result.terms.values(), w.cattle_pos, w.cattle_vel):
            digest.update(np.ascontiguousarray(array).tobytes())
        if step in SNAPSHOTS:
            out["cattle"].append(np.stack([w.cattle_pos[:, :16], w.cattle_vel[:, :16]]))
            out["drones"].append(np.stack([w.drone_pos, w.drone_vel]))
    final = {name: np.stack(values) for name, values in out.items()}
    final["obs"] = core.obs[0, :4].copy()
    final["digest"] = np.frombuffer(digest.digest(), dtype=np.uint8)
    core.close()
    return final


def platform() -> str:
    """The NumPy release and the CPU features its SIMD dispatch chose from: what the bits depend on."""
    from numpy._core._multiarray_umath import __cpu_features__

    features = ",".join(sorted(name for name, on in __cpu_features__.items() if on))
    return f"numpy {np.__version__}; {features}"


def write(path: Path = REFERENCE) -> None:
    """Record every case (run against the reference revision's tree)."""
    data: dict[str, np.ndarray] = {"platform": np.array(platform())}
    for case, overrides in RECORDED.items():
        data.update({f"{case}/{name}": value for name, value in rollout(overrides).items()})
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(path, **data)


@pytest.fixture(scope="module")
def stored() -> np.lib.npyio.NpzFile:
    return np.load(REFERENCE)


@pytest.fixture(scope="module")
def rollouts() -> dict[str, dict[str, np.ndarray]]:
    return {}


def _rollout(case: str, cache: dict[str, dict[str, np.ndarray]]) -> dict[str, np.ndarray]:
    if case not in cache:
        cache[case] = rollout(CASES[case])
    return cache[case]


@pytest.mark.parametrize("case", list(CASES))
def test_rollout_matches_the_reference_bit_for_bit(case: str, stored, rollouts) -> None:
    got = _rollout(case, rollouts)
    exact = str(stored["platform"]) == platform()
    for name, value in got.items():
        expected = stored[f"{case}/{name}"]
        assert value.shape == expected.shape, name
        if name == "digest":
            continue
        if exact and not np.array_equal(value, expected):
            gap = float(np.max(np.abs(value.astype(float) - expected.astype(float))))
            pytest.fail(f"{case}: {name} differs from the reference by up to {gap:.3g}")
        if not exact:
            np.testing.assert_allclose(value, expected, rtol=0, atol=PORTABLE_TOLERANCE, err_msg=name)
    # The kept arrays agree: the digest covers the rest (every cow, every observation, every term).
    if exact:
        assert np.array_equal(got["digest"], stored[f"{case}/digest"]), f"{case}: the full arrays differ"


@pytest.mark.parametrize("case", ["big_200x24", "big_panic_drive"])
def test_big_herd_is_within_rounding_of_the_kd_tree_order(case: str, stored, rollouts) -> None:
    got = _rollout(case, rollouts)
    for name, value in got.items():
        if name != "digest":
            np.testing.assert_allclose(
                value, stored[f"{case}_kd/{name}"], rtol=0, atol=KD_TOLERANCE, err_msg=name
            )
    # The lattice's order does show: the cows are not the KD-tree order's bits.
    assert not np.array_equal(got["cattle"], stored[f"{case}_kd/cattle"])


if __name__ == "__main__":
    if sys.argv[1:] != ["--write"]:
        raise SystemExit("usage: python tests/test_rollout_reference.py --write")
    write()
