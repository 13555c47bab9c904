"""Benchmark: the rule-based CBF herder (herdctl.control.cbf) stepping the kinematic world.

Measures, as medians over repeats (``act`` + ``HerdingWorld.step``, the paper's 16 cows, 60 Hz):

- steps/s for 1 world x 8 drones and for a batch of 16 worlds x 12 drones;
- the protocol batch: 100 worlds holding 20 episodes of each of 4, 6, 8, 10, 12 drones, timed after a
  15 s warm-up (the drones have reached the herd, where the QPs are active), and from it the estimated
  time of the full protocol: 5 drone counts x 100 episodes x 80 s (the paper's longest curriculum episode,
  docs/facts.md section 2) x 60 Hz = 2.4M world-steps, run as 5 such batches;
- per QP, the candidate solvers (quadprog, daqp, osqp, clarabel, proxsuite; those installed) on the very
  problems the filter sent to its solver in the protocol batch, with their largest deviation from DAQP.

Run: ``.venv/bin/python benchmarks/bench_cbf.py [--repeats N] [--steps N]`` (or ``main()``).
"""

from __future__ import annotations

import argparse
import importlib.util
import statistics
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from common import print_table  # noqa: E402

import herdctl.control.cbf as cbf_module  # noqa: E402
from herdctl.config.defaults import preset_config  # noqa: E402
from herdctl.config.schema import ShieldConfig, WorldConfig  # noqa: E402
from herdctl.control import CBFController, Controller, RandomController  # noqa: E402
from herdctl.world import HerdingWorld  # noqa: E402

COUNTS = (4, 6, 8, 10, 12)
EPISODES = 100
EPISODE_SECONDS = 80.0  # assumed paper episode length (curriculum: 40 or 80 s)
CONTROL_HZ = 60.0
PROTOCOL_WORLD_STEPS = len(COUNTS) * EPISODES * EPISODE_SECONDS * CONTROL_HZ
TARGET_S = 600.0  # issue 6: the full protocol for both controllers within 10 minutes


def _world(counts: np.ndarray) -> HerdingWorld:
    # The CBF herder on its own barriers: no safety shield (the default world has one).
    config = WorldConfig(shield=preset_config(ShieldConfig, "shield", "shield/off"))
    world = HerdingWorld(config, len(counts), seed=0)
    world.reset(scenario_ids=np.arange(len(counts)), drone_counts=counts)
    return world


def measure(
    make: Callable[[], Controller], counts: np.ndarray, steps: int, repeats: int, warmup_steps: int
) -> tuple[list[float], Controller]:
    """World-steps per second (worlds x steps / s) of ``repeats`` runs of ``steps`` steps, each run
    starting from the same state: the episodes reset and flown ``warmup_steps`` first (not timed)."""
    rates = []
    controller = make()
    for _ in range(repeats):
        world = _world(counts)
        controller.reset(world)
        for _ in range(warmup_steps):
            world.step(controller.act(world))
        start = time.perf_counter()
        for _ in range(steps):
            world.step(controller.act(world))
        rates.append(steps * world.n_worlds / (time.perf_counter() - start))
    return rates, controller


def capture_problems(counts: np.ndarray, steps: int, limit: int) -> list[tuple[np.ndarray, ...]]:
    """The QPs (H, f, A, b) the filter sends to its solver while flying ``counts`` for ``steps``."""
    captured: list[tuple[np.ndarray, ...]] = []
    original = cbf_module.solve_batch

    def spy(hessian, linear, rows, upper):  # type: ignore[no-untyped-def]
        for k in range(len(linear)):
            if len(captured) < limit:
                captured.append((hessian, linear[k], rows[k], upper[k]))
        return original(hessian, linear, rows, upper)

    cbf_module.solve_batch = spy
    try:
        world = _world(counts)
        controller = CBFController()
        controller.reset(world)
        for _ in range(steps):
            world.step(controller.act(world))
    finally:
        cbf_module.solve_batch = original
    return captured


def _solvers() -> dict[str, Callable[[np.ndarray, np.ndarray, np.ndarray, np.ndarray], np.ndarray | None]]:
    """Solve ``min 0.5 x'Hx + f'x s.t. A x <= b`` with each installed candidate; None when it fails."""
    found: dict[str, Callable] = {}
    if importlib.util.find_spec("daqp"):
        import daqp

        def run_daqp(H, f, A, b):  # type: ignore[no-untyped-def]
            m = len(b)
            x, _, flag, _ = daqp.solve(H, f, A, b, np.full(m, -1e30), np.zeros(m, dtype=np.intc))
            return x if flag == 1 else None

        found["daqp"] = run_daqp
    if importlib.util.find_spec("quadprog"):
        import quadprog

        def run_quadprog(H, f, A, b):  # type: ignore[no-untyped-def]
            try:
                return quadprog.solve_qp(H, -f, -A.T.copy(), -b, 0)[0]
            except ValueError:
                return None

        found["quadprog"] = run_quadprog
    if importlib.util.find_spec("osqp"):
        import osqp
        from scipy import sparse

        def run_osqp(H, f, A, b):  # type: ignore[no-untyped-def]
            solver = osqp.OSQP()
            solver.setup(
                sparse.csc_matrix(H), f, sparse.csc_matrix(A), np.full(len(b), -np.inf), b,
                verbose=False, eps_abs=1e-8, eps_rel=1e-8, polishing=True,
            )  # fmt: skip
            result = solver.solve()
            return result.x if result.info.status_val == 1 else None

        found["osqp"] = run_osqp
    if importlib.util.find_spec("clarabel"):
        import clarabel
        from scipy import sparse

        settings = clarabel.DefaultSettings()
        settings.verbose = False

        def run_clarabel(H, f, A, b):  # type: ignore[no-untyped-def]
            cones = [clarabel.NonnegativeConeT(len(b))]
            solver = clarabel.DefaultSolver(sparse.csc_matrix(H), f, sparse.csc_matrix(A), b, cones, settings)
            solution = solver.solve()
            return np.array(solution.x) if str(solution.status) == "Solved" else None

        found["clarabel"] = run_clarabel
    if importlib.util.find_spec("proxsuite"):
        import proxsuite

        def run_proxsuite(H, f, A, b):  # type: ignore[no-untyped-def]
            qp = proxsuite.proxqp.dense.QP(len(f), 0, len(b))
            qp.settings.eps_abs = 1e-9
            qp.settings.verbose = False
            qp.init(H, f, None, None, A, np.full(len(b), -1e20), b)
            qp.solve()
            return qp.results.x.copy()

        found["proxsuite"] = run_proxsuite
    return found


def compare_solvers(problems: Sequence[tuple[np.ndarray, ...]], repeats: int) -> list[list[object]]:
    """Rows of (solver, median us per QP, failures, largest |x - x_daqp|)."""
    solvers = _solvers()
    reference = [solvers["daqp"](*p) for p in problems] if "daqp" in solvers else None
    rows = []
    for name, solve in solvers.items():
        times, out = [], []
        for _ in range(repeats):
            start = time.perf_counter()
            out = [solve(*p) for p in problems]
            times.append((time.perf_counter() - start) / len(problems))
        failures = sum(x is None for x in out)
        deviation = "-"
        if reference is not None:
            pairs = [(x, r) for x, r in zip(out, reference, strict=True) if x is not None and r is not None]
            deviation = f"{max(float(np.abs(x - r).max()) for x, r in pairs):.1e}" if pairs else "-"
        rows.append([name, f"{1e6 * statistics.median(times):.1f}", failures, deviation])
    return sorted(rows, key=lambda r: float(r[1]))


def main(argv: list[str] | None = None) -> dict[str, float]:
    """Run the benchmark, print the tables, return the medians (world-steps/s, seconds)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--steps", type=int, default=300, help="timed steps per repeat")
    parser.add_argument("--warmup", type=float, default=15.0, help="simulated seconds before timing")
    parser.add_argument("--qps", type=int, default=2000, help="captured QPs for the solver comparison")
    args = parser.parse_args([] if argv is None else argv)
    warmup = round(args.warmup * CONTROL_HZ)
    protocol = np.repeat(COUNTS, 20)
    cases = [
        ("cbf", "1 world x 8 drones", np.array([8]), CBFController),
        ("cbf", "16 worlds x 12 drones", np.full(16, 12), CBFController),
        ("cbf", "protocol batch: 100 worlds x 4-12 drones", protocol, CBFController),
        ("random", "protocol batch: 100 worlds x 4-12 drones", protocol, RandomController),
    ]
    results: dict[str, float] = {}
    rows = []
    for name, label, counts, make in cases:
        repeats = args.repeats if len(counts) < 100 else max(1, min(args.repeats, 3))
        rates, controller = measure(make, counts, args.steps, repeats, warmup)
        median = statistics.median(rates)
        drone_steps = median * counts.mean()
        qp_share = "-"
        if isinstance(controller, CBFController):
            stats = controller.stats
            qp_share = f"{100 * stats.solved / max(stats.problems, 1):.1f} %"
        rows.append(
            [name, label, f"{median:,.0f}", f"{drone_steps:,.0f}", f"{median / len(counts):,.1f}", qp_share]
        )
        results[f"{name} {label}"] = median
    print_table(
        f"bench_cbf: act + world.step, median over repeats of {args.steps} steps after {args.warmup:g} s",
        ["controller", "case", "world-steps/s", "drone-steps/s", "steps/s per world", "QPs solved"],
        rows,
    )
    cbf_rate = results["cbf protocol batch: 100 worlds x 4-12 drones"]
    random_rate = results["random protocol batch: 100 worlds x 4-12 drones"]
    cbf_s = PROTOCOL_WORLD_STEPS / cbf_rate
    results["cbf protocol estimate s"] = cbf_s
    print(
        f"Full protocol estimate ({len(COUNTS)} drone counts x {EPISODES} episodes x {EPISODE_SECONDS:g} s "
        f"x {CONTROL_HZ:g} Hz = {PROTOCOL_WORLD_STEPS / 1e6:.1f}M world-steps, batches of 100 worlds): "
        f"CBF {cbf_s:,.0f} s; the world with random commands alone "
        f"{PROTOCOL_WORLD_STEPS / random_rate:,.0f} s; "
        f"target for CBF + RL together {TARGET_S:g} s, leaving {TARGET_S - cbf_s:,.0f} s for RL."
    )
    problems = capture_problems(protocol, warmup, args.qps)
    if problems:
        print_table(
            f"QP solvers on {len(problems)} QPs the filter solved ({problems[0][2].shape[0]} rows x "
            f"{problems[0][2].shape[1]} variables), median over {args.repeats} repeats",
            ["solver", "us per QP", "failures", "max |x - x_daqp|"],
            compare_solvers(problems, args.repeats),
        )
    return results


if __name__ == "__main__":
    main(sys.argv[1:])
