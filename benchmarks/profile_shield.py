"""Where the safety shield's time goes (issue 15): barriers, the QP, the infeasible fallback, per workload.

Records the inputs of every :meth:`herdctl.world.shield.Shield.filter` call on three workloads, then replays
them on a fresh shield with timers wrapped around the functions that do the work, and prints per workload:

1. what the shield had to do per step: flying drones, those with a sensed neighbour (a drone or cow within
   ``sensing_range``), those left with a barrier after the redundant ones are pruned, those whose command
   broke a barrier (a QP), the infeasible ones (the fallback), and the rows and broken rows per QP;
2. milliseconds per step and the share of the filter's time of each timed function (exclusive: a function's
   time leaves out the timed functions it calls, so the fallback's own QPs count as the QP).

Workloads (``shield=full`` unless ``--shield``): the training env (ring setup, 256 worlds x 12 slots) under
uniform random actions after 20 steps, the same env under the CBF herder's commands once the drones ring
the herd (``--herding-warmup`` steps, 600 = 10 s by default), and the rush controller at 12 drones in the
herd (16 worlds, after 5 s). The timers cost about a microsecond a call, a few dozen calls per step.

With ``shield.solver=exact`` (the default) the barriers and QPs run in one compiled call
(:func:`herdctl.world.shield_kernel.shield_step`), timed as a whole, the infeasible drones' fallback
included (from revision f3cbf85 on; an older tree's loop leaves the fallback to the NumPy functions below
it, which then time it).

Run: ``.venv/bin/python benchmarks/profile_shield.py [--steps N] [--repeats N] [--shield full|drones]``.
It imports whichever herdctl is first on ``PYTHONPATH``, so the same script profiles an older source tree
(functions that tree lacks are skipped).
"""

from __future__ import annotations

import argparse
import importlib
import statistics
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from common import print_table  # noqa: E402
from profile_train import Timers  # noqa: E402

from herdctl.config.hydra import compose  # noqa: E402
from herdctl.config.schema import world_config
from herdctl.control import CBFController, RushController  # noqa: E402
from herdctl.env import HerdingVecEnv  # noqa: E402
from herdctl.env.config import env_config  # noqa: E402
from herdctl.world import HerdingWorld, qp  # noqa: E402
from herdctl.world import shield as shield_module  # noqa: E402
from herdctl.world.shield import Shield  # noqa: E402

Call = tuple[np.ndarray, ...]  # the arguments of one Shield.filter call


def record_filter_calls(shield: Shield) -> list[Call]:
    """Keep a copy of the arguments of every later ``shield.filter`` call (an instance attribute)."""
    calls: list[Call] = []
    original = shield.filter

    def filter(*args: np.ndarray) -> tuple[np.ndarray, object]:
        calls.append(tuple(np.array(a, copy=True) for a in args))
        return original(*args)

    shield.filter = filter  # type: ignore[method-assign]
    return calls


def training_calls(shield: str, n_worlds: int, steps: int, herding_warmup: int | None) -> list[Call]:
    """The training env's filter calls: random actions, or (``herding_warmup`` steps in) the CBF herder's."""
    env = HerdingVecEnv(
        env_config(compose([f"shield={shield}"])), n_worlds, seed=0, global_state_in_obs=True, processes=1
    )
    try:
        env.reset()
        world = env.core.world
        rng = np.random.default_rng(0)
        herder = CBFController()
        herder.reset(world)

        def act() -> np.ndarray:
            if herding_warmup is None:
                return rng.uniform(-1.0, 1.0, size=(env.num_envs, 2)).astype(np.float32)
            return (herder.act(world) / world.config.env.drone.max_speed).reshape(-1, 2)

        for _ in range(20 if herding_warmup is None else herding_warmup):
            env.step(act())
        assert world.shield is not None
        calls = record_filter_calls(world.shield)
        for _ in range(steps):
            env.step(act())
        return calls
    finally:
        env.close()


def rush_calls(shield: str, steps: int) -> list[Call]:
    """The filter calls of rush at 12 drones (16 worlds), 5 s in: the drones press into the herd."""
    world = HerdingWorld(world_config(compose([f"shield={shield}", "drones.min=12", "drones.max=12"])), 16, 0)
    world.reset(drone_counts=12)
    rush = RushController()
    for _ in range(300):
        world.step(rush.act(world))
    assert world.shield is not None
    calls = record_filter_calls(world.shield)
    for _ in range(steps):
        world.step(rush.act(world))
    return calls


def _fresh(shield: str) -> Shield:
    config = world_config(compose([f"shield={shield}"]))
    return Shield(config.shield, config.env.drone, config.env.cattle.max_speed)


def workload_counts(shield: str, calls: list[Call]) -> dict[str, float]:
    """Per step: flying, sensed, kept (a barrier after pruning), QPs, infeasible; rows and broken per QP."""
    probe = _fresh(shield)
    flying = sensed = kept = 0
    rows_per_qp: list[int] = []
    broken_per_qp: list[int] = []
    for command, position, velocity, mask, cattle in calls:
        fw, fd = np.nonzero(mask)
        flying += fw.size
        every = probe.barrier_rows(position, velocity, mask, cattle, fw, fd, prune=False)
        sensed += int(every.valid.any(1).sum())
        rows = probe.barrier_rows(position, velocity, mask, cattle, fw, fd)
        kept += int(rows.valid.any(1).sum())
        u_ref = probe.reference(np.asarray(command, dtype=float)[fw, fd] * 1.0, velocity[fw, fd])
        breach = rows.breach(u_ref[:, 0], u_ref[:, 1])
        qp_rows = breach.max(-1, initial=-np.inf) > probe.config.tolerance
        rows_per_qp += rows.valid[qp_rows].sum(1).tolist()
        broken_per_qp += (breach[qp_rows] > probe.config.tolerance).sum(1).tolist()
        probe.filter(command, position, velocity, mask, cattle)
    n = len(calls)
    return {
        "flying": flying / n,
        "sensed": sensed / n,
        "kept": kept / n,
        "qp": probe.solved / n,
        "infeasible": probe.infeasible / n,
        "rows": statistics.median(rows_per_qp) if rows_per_qp else 0.0,
        "rows_max": max(rows_per_qp, default=0),
        "broken": statistics.median(broken_per_qp) if broken_per_qp else 0.0,
    }


def _plan() -> list[tuple[object, str, str]]:
    """The functions timed: (owner, attribute, label); missing ones are skipped."""
    try:  # the compiled loop (older trees have none)
        kernel: object = importlib.import_module("herdctl.world.shield_kernel")
    except ImportError:
        kernel = None
    return [
        (Shield, "filter", "filter: reference, breach check, scatter of results"),
        (kernel, "shield_step", "compiled loop: barriers, breach check, QPs (and fallback)"),
        (Shield, "barrier_rows", "barriers: sensing, distances, layout"),
        (Shield, "_rows", "barriers: rows (h, L_f h) of sensed pairs"),
        (Shield, "_block", "barriers: pruning, layout"),
        (Shield, "solve", "QP: layout"),
        (shield_module.BarrierRows, "compact", "QP: layout"),
        (shield_module, "project_planar", "QP: numpy enumeration"),
        (qp, "project_planar", "QP: numpy enumeration"),
        (Shield, "relax", "fallback: priorities"),
        (Shield, "_least_relaxation", "fallback: least relaxation (DAQP rows)"),
        (shield_module, "solve_batch", "fallback: DAQP calls"),
    ]


def profile(shield: str, calls: list[Call], repeats: int) -> tuple[float, dict[str, float]]:
    """Median ms per step of the plain filter over ``repeats`` replays, and the timed shares (one replay)."""
    times = []
    for _ in range(repeats):
        fresh = _fresh(shield)
        start = time.perf_counter()
        for call in calls:
            fresh.filter(*call)
        times.append(time.perf_counter() - start)
    timers = Timers()
    for owner, name, label in _plan():
        timers.wrap(owner, name, label)
    try:
        fresh = _fresh(shield)
        for call in calls:
            fresh.filter(*call)
    finally:
        timers.restore()
    return 1e3 * statistics.median(times) / len(calls), dict(timers.totals)


def main(steps: int = 20, repeats: int = 5, shield: str = "full", herding_warmup: int = 600) -> None:
    workloads: list[tuple[str, Callable[[], list[Call]]]] = [
        ("training env, random actions", lambda: training_calls(shield, 256, steps, None)),
        ("training env, CBF herder", lambda: training_calls(shield, 256, steps, herding_warmup)),
        ("rush, 12 drones in the herd", lambda: rush_calls(shield, 3 * steps)),
    ]
    for label, record in workloads:
        calls = record()
        counts = workload_counts(shield, calls)
        print_table(
            f"profile_shield: shield={shield}, {label}: work per step ({len(calls)} steps)",
            ("flying", "sensed", "with a kept barrier", "QPs", "infeasible", "rows / QP", "broken / QP"),
            [
                (
                    f"{counts['flying']:.0f}",
                    f"{counts['sensed']:.0f}",
                    f"{counts['kept']:.0f}",
                    f"{counts['qp']:.1f}",
                    f"{counts['infeasible']:.1f}",
                    f"median {counts['rows']:.0f}, max {counts['rows_max']}",
                    f"median {counts['broken']:.0f}",
                )
            ],
        )
        ms, totals = profile(shield, calls, repeats)
        timed = sum(totals.values())
        rows = [
            (name, f"{1e3 * total / len(calls):.2f}", f"{100 * total / timed:.0f} %")
            for name, total in sorted(totals.items(), key=lambda item: -item[1])
        ]
        rows.append(("all (untimed replay, median of repeats)", f"{ms:.2f}", "-"))
        print_table(
            f"profile_shield: shield={shield}, {label}: where the filter's time goes (exclusive)",
            ("function", "ms/step", "share"),
            rows,
        )


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=20, help="steps recorded per workload (rush: 3x)")
    parser.add_argument("--repeats", type=int, default=5, help="untimed replays for the total (median)")
    parser.add_argument("--shield", default="full", choices=("full", "drones"))
    parser.add_argument("--herding-warmup", type=int, default=600, help="CBF steps before recording")
    args = parser.parse_args()
    main(steps=args.steps, repeats=args.repeats, shield=args.shield, herding_warmup=args.herding_warmup)
