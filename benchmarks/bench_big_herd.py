"""World plus environment speed at farm scale (issue 16): one world of 200 cows and 24 drones.

``HerdingEnvCore.step`` on one world (cattle flocking with a KD-tree past ``dense_max_cows``, the drone
backend, observations of the whole herd, rewards and terminations), kinematic backend, uniform random
actions, no auto-reset (an episode that ends keeps stepping: the cost per step is the same). Rows: the
default world (``shield=drones``), the drive task (``task=drive reward=drive``, its goal terms on top),
``shield=full`` (every drone-cow barrier in the QP), ``shield=off`` (the shield's share), and the paper's
16 cows x 8 drones for scale. The figure is control steps of the one world per second (each step moves all
24 drones), median of repeats.

Run: ``.venv/bin/python benchmarks/bench_big_herd.py``. Target (issue 16): at least 2,000 steps/s for the
200 x 24 world.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import median_rate, print_table  # noqa: E402

from herdctl.config.hydra import compose  # noqa: E402
from herdctl.env import HerdingEnvCore  # noqa: E402
from herdctl.env.config import env_config  # noqa: E402

TARGET = 2_000  # world steps/s

CASES: dict[str, list[str]] = {
    "200 cows x 24 drones, shield=drones": [],
    "200 cows x 24 drones, task=drive reward=drive": ["task=drive", "reward=drive"],
    "200 cows x 24 drones, shield=full": ["shield=full"],
    "200 cows x 24 drones, shield=off": ["shield=off"],
    "16 cows x 8 drones (paper), shield=drones": ["env.cattle.count=16", "drones.min=8", "drones.max=8"],
}
BIG = ["env.cattle.count=200", "drones.min=24", "drones.max=24"]


def step_rate(overrides: list[str], steps: int, repeats: int) -> float:
    """Median world steps per second of one world under ``overrides``."""
    core = HerdingEnvCore(env_config(compose([*BIG, *overrides])), 1, seed=0)
    count = core.n_slots
    core.reset(scenario_ids=np.array([0]), drone_counts=count)
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1.0, 1.0, size=(steps, 1, count, 2))

    def run() -> int:
        for a in actions:
            core.step(a)
        return steps

    rate, _ = median_rate(run, repeats=repeats)
    core.close()
    return rate


def main(steps: int = 600, repeats: int = 5) -> dict[str, float]:
    """Measure every case (interleaved by repeat would mix their caches: each case runs its repeats in a
    row), print a table and return ``{case: steps/s}``."""
    out = {name: step_rate(overrides, steps, repeats) for name, overrides in CASES.items()}
    print_table(
        f"one world, {steps} steps x {repeats} repeats, median (target {TARGET:,}/s at 200 x 24)",
        ("case", "world steps/s", "target"),
        [
            (name, f"{rate:,.0f}", "met" if rate >= TARGET else "NOT met")
            if name.startswith("200")
            else (name, f"{rate:,.0f}", "-")
            for name, rate in out.items()
        ],
    )
    return out


if __name__ == "__main__":
    main()
