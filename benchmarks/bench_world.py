"""World step speed and memory (issue 2): cattle and drones, no observations or rewards.

Run: ``make bench`` or ``.venv/bin/python benchmarks/bench_world.py``. Targets on the 2-core reference
machine, for the still herd (the default cattle preset): 64 worlds x 12 drones x 16 cows >= 100,000
world-steps/s; 1 world x 200 cows x 24 drones >= 2,000 steps/s. The moving herd (``env/cattle=moving``:
a drifting consensus point, grazing noise, a wider reaction radius) is measured beside it, interleaved
(still, moving, still, moving, ...), and its cost printed as the ratio of the medians.
"""

from __future__ import annotations

import statistics
import sys
import time
import tracemalloc
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import median_rate, print_table  # noqa: E402

from herdctl.config.hydra import compose  # noqa: E402
from herdctl.config.schema import world_config
from herdctl.world import HerdingWorld  # noqa: E402


def make_world(n_worlds: int, n_cows: int, n_drones: int, cattle: str = "still") -> HerdingWorld:
    cfg = world_config(
        compose(
            [
                f"env/cattle={cattle}",
                f"env.cattle.count={n_cows}",
                f"drones.min={n_drones}",
                f"drones.max={n_drones}",
            ]
        )
    )
    world = HerdingWorld(cfg, n_worlds=n_worlds, seed=0)
    world.reset()
    return world


def _runner(world: HerdingWorld, steps: int):
    """A timed run of ``steps`` world steps, after the drones have left their spawn (a steady state)."""
    rng = np.random.default_rng(0)
    command = rng.uniform(-2.5, 2.5, size=(world.n_worlds, world.n_slots, 2))
    for _ in range(60):
        world.step(command)

    def run() -> int:
        for _ in range(steps):
            world.step(command)
        return steps * world.n_worlds

    return run


def step_rate(world: HerdingWorld, steps: int, repeats: int) -> float:
    """Median world-steps per second (one batched step of W worlds counts W)."""
    rate, _ = median_rate(_runner(world, steps), repeats=repeats)
    return rate


def interleaved_rates(worlds: dict[str, HerdingWorld], steps: int, repeats: int) -> dict[str, float]:
    """Median world-steps per second of each world, timed in turns (A, B, A, B, ...), so that a machine
    whose speed drifts slows every variant alike."""
    runners = {name: _runner(world, steps) for name, world in worlds.items()}
    rates: dict[str, list[float]] = {name: [] for name in worlds}
    for run in runners.values():
        run()  # warm-up
    for _ in range(repeats):
        for name, run in runners.items():
            start = time.perf_counter()
            units = run()
            rates[name].append(units / (time.perf_counter() - start))
    return {name: statistics.median(r) for name, r in rates.items()}


def memory_per_world(world: HerdingWorld) -> tuple[float, float]:
    """(state bytes per world, peak transient bytes per world during one step)."""
    drones = world.drones
    state = sum(
        a.nbytes
        for a in (world.cattle_pos, world.cattle_vel, world.steps, world.scenario_id, world.episodes_started)
    )
    state += sum(a.nbytes for a in vars(world.herd).values() if isinstance(a, np.ndarray))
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
        worlds = {name: make_world(n_worlds, n_cows, n_drones, name) for name in ("still", "moving")}
        rates = interleaved_rates(worlds, steps, repeats=5)
        for name, world in worlds.items():
            rate = rates[name]
            state, peak = memory_per_world(world)
            rows.append(
                (
                    f"{n_worlds} x {n_cows} cows x {n_drones} drones",
                    name,
                    f"{rate:,.0f}",
                    f"{target:,}"
                    if name == "still"
                    else f"{rates['still'] / rate:.2f}x the still herd's time",
                    ("yes" if rate >= target else "NO") if name == "still" else "",
                    f"{state / 1024:.1f} KiB",
                    f"{peak / 1024:.1f} KiB",
                )
            )
    print_table(
        "World step (issue 2), median of 5, still and moving herd interleaved",
        [
            "worlds x herd x drones",
            "cattle",
            "world-steps/s",
            "target",
            "met",
            "state/world",
            "step peak/world",
        ],
        rows,
    )


if __name__ == "__main__":
    main()
