"""pybullet backend speed (issue 3): real-time factor of the herding world on rigid-body drones.

One world, 12 Crazyflie 2.x drones, the paper's 16 cows, physics 240 Hz, control 60 Hz, one process.
The drones spawn as in an episode and fly herder-like commands (a new speed and a turn of up to 135
degrees every 1 to 3 s), all the same sequence so that they never collide. Real-time factor = simulated
seconds / wall seconds, median over repeats. Rows: the default attitude loop (120 Hz), the 240 Hz option,
and the drone backend alone (no cattle) to show the split.

Run: ``make bench`` or ``.venv/bin/python benchmarks/bench_pybullet.py``. Target on the 2-core reference
machine: at least 30x real time for the default row (the paper's own environment: about 1x with 12 drones).
"""

from __future__ import annotations

import dataclasses
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import print_table  # noqa: E402

from herdctl.config.defaults import preset_config  # noqa: E402
from herdctl.config.schema import DronesConfig, EnvConfig, PybulletConfig, ShieldConfig, WorldConfig  # noqa: E402
from herdctl.world import HerdingWorld  # noqa: E402
from herdctl.world.pybullet import PybulletDrones, turning_commands  # noqa: E402

TARGET = 30.0  # x real time
N_DRONES = 12


def real_time_factor(env: EnvConfig, seconds: float, repeats: int, with_cattle: bool) -> tuple[float, int]:
    """Median real-time factor over ``repeats`` runs of ``seconds`` simulated seconds (after one warm-up
    run), and the number of control steps with a drone-drone contact in the warm-up run.

    Every run starts the same episode afresh; the reset (loading the bodies, a few ms) is not timed.
    All drones fly one command sequence, so they keep their spawn spacing: an episode ends at the first
    collision, and bodies pressed together would time pybullet's contact solver instead of flight.
    """
    off = preset_config(ShieldConfig, "shield", "shield/off")  # the backend alone, no shield's QPs
    config = WorldConfig(env=env, drones=DronesConfig(min=N_DRONES, max=N_DRONES), shield=off)
    one_drone = turning_commands(seconds, env.dt, 1, seed=0, max_speed=env.drone.max_speed)
    commands = np.broadcast_to(one_drone[:, None], (len(one_drone), 1, N_DRONES, 2))
    world = HerdingWorld(config, n_worlds=1, seed=0)
    drones = world.drones
    assert isinstance(drones, PybulletDrones)
    step = world.step if with_cattle else drones.step
    # The warm-up run also counts contacts: a check on the workload, kept out of the timed runs.
    world.reset(scenario_ids=np.array([0]))
    contact_steps = 0
    for command in commands:
        step(command)
        contact_steps += int(drones.collisions().any_contact[0])
    rates = []
    for _ in range(repeats):
        world.reset(scenario_ids=np.array([0]))
        start = time.perf_counter()
        for command in commands:
            step(command)
        rates.append(seconds / (time.perf_counter() - start))
    world.close()
    return statistics.median(rates), contact_steps


def main(seconds: float = 10.0, repeats: int = 5) -> dict[str, float]:
    """Measure each row, print a table, return ``{row: real-time factor}``."""
    default = EnvConfig(backend="pybullet")
    fine = dataclasses.replace(default, pybullet=PybulletConfig(attitude_hz=240.0))
    cases = (
        ("world, attitude 120 Hz (default)", default, True, True),
        ("world, attitude 240 Hz", fine, True, False),
        ("drones alone, attitude 120 Hz", default, False, False),
    )
    rows, results = [], {}
    for name, env, with_cattle, is_target in cases:
        rate, contact_steps = real_time_factor(env, seconds, repeats, with_cattle)
        results[name] = rate
        target = f">= {TARGET:g}x: {'met' if rate >= TARGET else 'NOT met'}" if is_target else "-"
        herd = f"1 x {N_DRONES} drones x {env.cattle.count if with_cattle else 0} cows"
        rows.append((name, herd, f"{rate:.1f}x", f"{1e3 / rate:.1f}", contact_steps, target))
    print_table(
        f"bench_pybullet: 240 Hz physics, 60 Hz control, median of {repeats} x {seconds:g} s simulated",
        ("case", "world", "real-time factor", "wall ms per sim s", "contact steps", "target"),
        rows,
    )
    return results


if __name__ == "__main__":
    main()
