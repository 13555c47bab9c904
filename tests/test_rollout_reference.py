"""Seeded rollouts of the world plus environment against stored reference values (issue 16).

The compiled kernels of the cattle step, the drones' geometry and the enclosure test
(:mod:`herdctl.world.step_kernel`) must leave every trajectory as the NumPy code before them left it. Each
case below steps :class:`herdctl.env.HerdingEnvCore` from fixed scenarios under a fixed sequence of random
actions and compares what it gave with ``tests/data/rollout_reference.npz``, recorded at revision 3c9fbd0
(before the kernels) by running this file as a script against that revision's tree::

    git archive 3c9fbd0 | tar -x -C /tmp/base
    PYTHONPATH=/tmp/base python tests/test_rollout_reference.py --write

Two sizes: the paper's 16 cows x 8 drones and the issue's 200 cows x 24 drones, shield on, and the 200-cow
herd again as the panicking herd on the drive task (the push's nearest-drone pass and the goal terms).
NumPy's transcendental functions (``exp``, ``arctan2``, ``log``) take SIMD paths chosen per CPU, so the bits
are those of this machine's CPU family; on another the comparison may need the tolerance the test reports.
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
CASES: dict[str, list[str]] = {
    "paper_16x8": ["env.cattle.count=16", "drones.min=8", "drones.max=8", "shield=full"],
    "big_200x24": ["env.cattle.count=200", "drones.min=24", "drones.max=24", "shield=full"],
    "big_panic_drive": [
        "env.cattle.count=200",
        "drones.min=24",
        "drones.max=24",
        "shield=full",
        "env/cattle=panic",
        "task=drive",
        "reward=drive",
    ],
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


def write(path: Path = REFERENCE) -> None:
    """Record every case (run against the reference revision's tree)."""
    data = {}
    for case, overrides in CASES.items():
        data.update({f"{case}/{name}": value for name, value in rollout(overrides).items()})
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(path, **data)


@pytest.mark.parametrize("case", list(CASES))
def test_rollout_matches_the_reference_bit_for_bit(case: str) -> None:
    stored = np.load(REFERENCE)
    got = rollout(CASES[case])
    for name, value in got.items():
        expected = stored[f"{case}/{name}"]
        assert value.shape == expected.shape, name
        if name != "digest" and not np.array_equal(value, expected):
            gap = float(np.max(np.abs(value.astype(float) - expected.astype(float))))
            pytest.fail(f"{case}: {name} differs from the reference by up to {gap:.3g}")
    # The kept arrays agree: the digest covers the rest (every cow, every observation, every term).
    assert np.array_equal(got["digest"], stored[f"{case}/digest"]), f"{case}: the full arrays differ"


if __name__ == "__main__":
    if sys.argv[1:] != ["--write"]:
        raise SystemExit("usage: python tests/test_rollout_reference.py --write")
    write()
