"""World step speed and memory (issue 2): cattle and drones, no observations or rewards.

Run: ``make bench`` or ``.venv/bin/python benchmarks/bench_world.py``. Targets on the 2-core reference
machine: 64 worlds x 12 drones x 16 cows >= 100,000 world-steps/s; 1 world x 200 cows x 24 drones >= 2,000
steps/s.
"""

from __future__ import annotations

import sys
import tracemalloc
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import median_rate, print_table  # noqa: E402

from herdctl.config import CattleConfig, DronesConfig, EnvConfig, WorldConfig  # noqa: E402
from herdctl.world import HerdingWorld  # noqa: E402


def make_world(n_worlds: int, n_cows: int, n_drones: int) -> HerdingWorld:
    cfg = WorldConfig(
        env=EnvConfig(cattle=CattleConfig(count=n_cows)),
        drones=DronesConfig(min=n_drones, max=n_drones),
    )
    world = HerdingWorld(cfg, n_worlds=n_worlds, seed=0)
    world.reset()
    return world


def step_rate(world: HerdingWorld, steps: int, repeats: int) -> float:
    """Median world-steps per second (one batched step of W worlds counts W)."""
    rng = np.random.default_rng(0)
    command = rng.uniform(-2.5, 2.5, size=(world.n_worlds, world.n_slots, 2))
    # Let the drones reach the herd's neighbourhood region of state space first: a steady state, not spawn.
    for _ in range(60):
        world.step(command)

    def run() -> int:
        for _ in range(steps):
            world.step(command)
        return steps * world.n_worlds

    rate, _ = median_rate(run, repeats=repeats)
    return rate


def memory_per_world(world: HerdingWorld) -> tuple[float, float]:
    """(state bytes per world, peak transient bytes per world during one step)."""
    drones = world.drones
    state = sum(
        a.nbytes
        for a in (world.cattle_pos, world.cattle_vel, world.steps, world.scenario_id, world.episodes_started)
    )
    state += sum(a.nbytes for a in vars(drones).values() if isinstance(a, np.ndarray))
    command = np.zeros((world.n_worlds, world.n_slots, 2))
    tracemalloc.start()
    world.step(command)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    return state / world.n_worlds, peak / world.n_worlds


def main() -> None:
    rows = []
    for n_worlds, n_cows, n_drones, target, steps in ((64, 16, 12, 100_000, 400), (1, 200, 24, 2_000, 1_000)):
        world = make_world(n_worlds, n_cows, n_drones)
        rate = step_rate(world, steps, repeats=5)
        state, peak = memory_per_world(world)
        rows.append(
            (
                f"{n_worlds} x {n_cows} cows x {n_drones} drones",
                f"{rate:,.0f}",
                f"{target:,}",
                "yes" if rate >= target else "NO",
                f"{state / 1024:.1f} KiB",
                f"{peak / 1024:.1f} KiB",
            )
        )
    print_table(
        "World step (issue 2), median of 5",
        ["worlds x herd x drones", "world-steps/s", "target", "met", "state/world", "step peak/world"],
        rows,
    )


if __name__ == "__main__":
    main()
