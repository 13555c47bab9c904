"""World plus environment speed at farm scale (issue 16): one world of 200 cows and 24 drones.

``HerdingEnvCore.step`` on one world (cattle flocking with a KD-tree past ``dense_max_cows``, the drone
backend, observations of the whole herd, rewards and terminations), kinematic backend, uniform random
actions, no auto-reset (an episode that ends keeps stepping: the cost per step is the same). Rows: the
default world (``shield=drones``), the drive task (``task=drive reward=drive``, its goal terms on top),
``shield=full`` (every drone-cow barrier in the QP), ``shield=off`` (the shield's share), the paper's
16 cows x 8 drones for scale, and the training size (the default config, 256 worlds x 12 drone slots, 16
cows, 4-12 drones a world), which a change for the big world must not slow down. The figure is control
steps of the core per second (each step moves every drone of every world), median of repeats; beside it
the same from the process's CPU time, which on a machine shared with other work is close to what the wall
time would be on a quiet one (the step runs on one thread).

With ``--against REV`` (a git revision, e.g. ``main``) every case is timed in this tree and in that
revision's (``git archive`` into a temporary folder), each measurement a fresh Python process importing
one tree's ``herdctl``, in turns (this tree, REV, then REV, this tree, ...), so that a drift of the
machine's load falls on both; the table gives both medians and the ratio of the medians.

Run: ``.venv/bin/python benchmarks/bench_big_herd.py [--steps N] [--repeats N] [--against REV]
[--cases SUBSTRING]``. Target (issue 16): at least 2,000 steps/s for the 200 x 24 world.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import print_table  # noqa: E402

TARGET = 2_000  # world steps/s
ROOT = Path(__file__).resolve().parent.parent

BIG = ["env.cattle.count=200", "drones.min=24", "drones.max=24"]
TRAINING = "training: 256 worlds x 12 drones, 16 cows (default)"
# name -> (overrides, worlds)
CASES: dict[str, tuple[list[str], int]] = {
    "200 cows x 24 drones, shield=drones": (BIG, 1),
    "200 cows x 24 drones, task=drive reward=drive": ([*BIG, "task=drive", "reward=drive"], 1),
    "200 cows x 24 drones, shield=full": ([*BIG, "shield=full"], 1),
    "200 cows x 24 drones, shield=off": ([*BIG, "shield=off"], 1),
    "16 cows x 8 drones (paper), shield=drones": (["env.cattle.count=16", "drones.min=8", "drones.max=8"], 1),
    TRAINING: ([], 256),
}


def step_rates(case: str, steps: int, repeats: int) -> tuple[list[float], list[float]]:
    """Core steps per second of ``case``, by wall time and by the process's CPU time, one per repeat (after
    one warm-up run of ``steps`` steps), from the ``herdctl`` this process imports."""
    from herdctl.config.hydra import compose
    from herdctl.env import HerdingEnvCore
    from herdctl.env.config import env_config

    overrides, worlds = CASES[case]
    core = HerdingEnvCore(env_config(compose(overrides)), worlds, seed=0)
    if worlds == 1:
        core.reset(scenario_ids=np.array([0]), drone_counts=core.n_slots)
    else:
        core.reset()
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1.0, 1.0, size=(steps, worlds, core.n_slots, 2))
    wall, cpu = [], []
    for repeat in range(repeats + 1):
        start, start_cpu = time.perf_counter(), time.process_time()
        for a in actions:
            core.step(a)
        if repeat:  # the first run warms up (numba's cache, NumPy's buffers)
            wall.append(steps / (time.perf_counter() - start))
            cpu.append(steps / (time.process_time() - start_cpu))
    core.close()
    return wall, cpu


def _in_tree(tree: Path, case: str, steps: int) -> tuple[float, float]:
    """One measurement of ``case`` in a fresh process importing ``tree``'s ``herdctl``."""
    env = {**os.environ, "PYTHONPATH": str(tree)}
    cmd = [sys.executable, str(Path(__file__).resolve()), "--child", case, "--steps", str(steps)]
    done = subprocess.run(cmd, env=env, cwd=tree, capture_output=True, text=True, check=False)
    lines = [line for line in done.stdout.splitlines() if line.startswith("{")]
    if done.returncode or not lines:
        raise SystemExit(f"error: {case!r} failed in {tree} (exit {done.returncode}):\n{done.stderr[-2000:]}")
    out = json.loads(lines[-1])
    return out["wall"], out["cpu"]


def _export(revision: str) -> Path:
    """``revision``'s tree, ``git archive``-d into a temporary folder."""
    folder = Path(tempfile.mkdtemp(prefix="bench_big_herd_"))
    archive = subprocess.run(["git", "-C", str(ROOT), "archive", revision], check=True, capture_output=True)
    subprocess.run(["tar", "-x", "-C", str(folder)], input=archive.stdout, check=True)
    return folder


def against(revision: str, cases: list[str], steps: int, repeats: int) -> dict[str, dict[str, float]]:
    """Every case in this tree and in ``revision``'s, in turns; prints a table and returns the medians."""
    base = _export(revision)
    sides = {"this tree": ROOT, revision: base}
    runs: dict[tuple[str, str], list[tuple[float, float]]] = {}
    for repeat in range(repeats):
        for case in cases:
            order = list(sides) if repeat % 2 == 0 else list(sides)[::-1]
            for side in order:
                runs.setdefault((case, side), []).append(_in_tree(sides[side], case, steps))
                wall, cpu = runs[(case, side)][-1]
                print(
                    f"{case} | {side} | {wall:,.0f} wall, {cpu:,.0f} cpu steps/s", file=sys.stderr, flush=True
                )
    figures = {}
    rows = []
    for case in cases:
        ours = [r[0] for r in runs[(case, "this tree")]]
        ours_cpu = [r[1] for r in runs[(case, "this tree")]]
        theirs = [r[0] for r in runs[(case, revision)]]
        theirs_cpu = [r[1] for r in runs[(case, revision)]]
        m, mc, b, bc = map(statistics.median, (ours, ours_cpu, theirs, theirs_cpu))
        figures[case] = {"this": m, "this_cpu": mc, "base": b, "base_cpu": bc}
        rows.append(
            (case, f"{m:,.0f}", f"{mc:,.0f}", f"{b:,.0f}", f"{bc:,.0f}", f"{m / b:.2f}x", f"{mc / bc:.2f}x")
        )
    print_table(
        f"core steps/s, this tree against {revision}, {steps} steps x {repeats} repeats in turns, median",
        (
            "case",
            "this (wall)",
            "this (cpu)",
            f"{revision} (wall)",
            f"{revision} (cpu)",
            "ratio",
            "ratio (cpu)",
        ),
        rows,
    )
    return figures


def main(argv: list[str] | None = None) -> dict[str, float]:
    """Measure every case (each runs its repeats in a row), print a table and return ``{case: steps/s}``;
    with ``--against`` compare with a revision instead."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=600, help="steps per repeat (training size: a tenth)")
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--against", help="a git revision to time in turns with this tree")
    parser.add_argument("--cases", default="", help="only the cases whose name contains this")
    parser.add_argument("--child", help=argparse.SUPPRESS)  # one measurement, as JSON on stdout
    args = parser.parse_args([] if argv is None else argv)
    if args.child:
        steps = max(1, args.steps // 10) if args.child == TRAINING else args.steps
        wall, cpu = step_rates(args.child, steps, 1)
        print(json.dumps({"wall": wall[0], "cpu": cpu[0]}))
        return {}
    cases = [case for case in CASES if args.cases in case]
    if not cases:
        raise SystemExit(f"error: no case matches --cases {args.cases!r}: allowed a part of {list(CASES)}")
    if args.against:
        against(args.against, cases, args.steps, args.repeats)
        return {}
    out = {}
    rows = []
    for case in cases:
        steps = max(1, args.steps // 10) if case == TRAINING else args.steps
        wall, cpu = step_rates(case, steps, args.repeats)
        out[case] = statistics.median(wall)
        met = ("met" if out[case] >= TARGET else "NOT met") if case.startswith("200") else "-"
        rows.append((case, f"{out[case]:,.0f}", f"{statistics.median(cpu):,.0f}", met))
    print_table(
        f"one world (training: 256), {args.steps} steps x {args.repeats} repeats, median "
        f"(target {TARGET:,}/s at 200 x 24)",
        ("case", "core steps/s (wall)", "(cpu)", "target"),
        rows,
    )
    return out


if __name__ == "__main__":
    main(sys.argv[1:])
