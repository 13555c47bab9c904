"""Training throughput (issues 5, 20): agent-steps per second of ``herdctl train``, end to end.

One curriculum level of the default config at a time (``formation-1`` and ``herding-1`` unless told: 4-12
drones, 30 and 80 s episodes), trained for a fixed number of agent-steps in a temporary run folder:
rollouts, PPO updates, episode bookkeeping, checkpoints and the MCAP log all count. Agent-steps are steps
of drones that fly (padded drone slots do not count, though they cost). The split between rollout
collection and PPO updates is timed around SB3's ``collect_rollouts`` and ``train``. Every run is a fresh
Python process, so that no run inherits another's threads, memory or warmed caches.

``--baseline <source tree>`` compares against another revision of herdctl (a checkout or ``git worktree``
whose ``herdctl/`` package the runs import instead of this one): the runs alternate, baseline then this
tree, then this tree then baseline (A B B A ...), level by level, so that a drift of the machine's speed
falls on both alike; the table gives each side's median and the ratio of the medians, and each pair's
ratio. On a machine shared with other work the absolute figures wander; the ratio is the figure to read.

Each run's CPU seconds per million agent-steps are reported too, the training process's and all
processes' (with the environment's worker): on a machine where other work takes the cores, wall time
also counts the waits for a core, CPU time does not. With ``algo.torch_threads=1`` the training process's
CPU time is what its wall time would be on a quiet machine, near enough (it is the critical path: its
worker waits for it); with 2 torch threads on a busy machine, OpenMP's threads spin at every parallel
region while their partner waits for a core, and both figures mostly measure the machine's load.

Run: ``make bench`` or ``.venv/bin/python benchmarks/bench_train.py [level ...] [overrides ...]
[--steps N] [--repeats N] [--baseline DIR]``, e.g. ``git worktree add /tmp/old43 43b66e6`` then
``benchmarks/bench_train.py --baseline /tmp/old43``. Target on the 2-core reference machine, with nothing
else running: at least 60,000 agent-steps/s at herding-1, median of 3 repeats.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
from common import print_table  # noqa: E402

TARGET = 60_000  # agent-steps/s
STEPS = 2_000_000  # agent-steps per repeat
LEVELS = ("formation-1", "herding-1")


# Where each name this script uses lives, newest layout first: a --baseline tree from before the package's
# reorganisation (issue 18; e.g. 43b66e6, the revision issue 20's target is measured against) has the older
# module paths, and both sides must run this same script so that they measure the same thing.
API_MODULES: dict[str, tuple[str, ...]] = {
    "compose": ("herdctl.config.hydra", "herdctl.configuration"),
    "plan_training": ("herdctl.train.plan", "herdctl.train.trainer"),
    "RunFolder": ("herdctl.tracking",),
    "Trainer": ("herdctl.train.trainer",),
    "CurriculumCallback": ("herdctl.train.callback", "herdctl.train.trainer"),
}


def herdctl_api(name: str) -> Any:
    """``name`` (a key of :data:`API_MODULES`) from the first of its modules that the imported herdctl has
    and that defines it; SystemExit naming the modules tried where none does."""
    import importlib

    for module in API_MODULES[name]:
        try:
            found = importlib.import_module(module)
        except ModuleNotFoundError as exc:
            if exc.name is None or not module.startswith(exc.name):
                raise  # the module exists but one of its own imports is missing: a real error
            continue
        if hasattr(found, name):
            return getattr(found, name)
    import herdctl

    raise SystemExit(
        f"error: the herdctl at {Path(herdctl.__file__).parent} defines no {name} in "
        f"{' or '.join(API_MODULES[name])}: this script cannot train with it"
    )


def level_plan(level: str, overrides: list[str], steps: int, seed: int) -> Any:
    """The default config's :class:`TrainingPlan` cut to one level, ``level``, trained for ``steps``
    agent-steps whatever its success rate."""
    compose, plan_training = herdctl_api("compose"), herdctl_api("plan_training")
    cfg = compose(["train.trajectory_every=0", "train.display=plain", f"seed={seed}", *overrides])
    plan = plan_training(cfg)
    names = [lv.name for lv in plan.curriculum.levels]
    if level not in names:
        raise SystemExit(f"error: level {level!r} is not in the curriculum: allowed {', '.join(names)}")
    k = names.index(level)
    lv = plan.curriculum.levels[k]
    lv = dataclasses.replace(
        lv, promotion=dataclasses.replace(lv.promotion, max_timesteps=steps, success_rate=1.0, window=10**6)
    )
    return dataclasses.replace(
        plan,
        curriculum=dataclasses.replace(plan.curriculum, levels=(lv,), start_level=0),
        tasks=(plan.tasks[k],),
    )


def train_once(level: str, overrides: list[str], steps: int, seed: int) -> dict[str, float]:
    """One level for ``steps`` agent-steps, in this process; ``{rate, rollout_s, update_s, wall_s,
    cpu_main_s, cpu_workers_s}`` (CPU seconds, user and system, of this process's threads and of the
    environment's worker processes)."""
    RunFolder, Trainer = herdctl_api("RunFolder"), herdctl_api("Trainer")
    CurriculumCallback = herdctl_api("CurriculumCallback")
    plan = level_plan(level, overrides, steps, seed)
    with tempfile.TemporaryDirectory() as tmp:
        run = RunFolder.create(tmp, "bench", plan.config, seed=seed)
        trainer = Trainer(plan, run)
        # Rollout time: from a rollout's start to its end; the PPO update runs between one's end and the
        # next one's start (patched on the callback's class, so that checkpoints stay picklable).
        timers = {"collect_rollouts": 0.0, "train": 0.0, "mark": None}
        on_start, on_end = CurriculumCallback._on_rollout_start, CurriculumCallback._on_rollout_end

        def rollout_start(self):
            now = time.perf_counter()
            if timers["mark"] is not None:
                timers["train"] += now - timers["mark"]
            timers["mark"] = now
            on_start(self)

        def rollout_end(self):
            now = time.perf_counter()
            timers["collect_rollouts"] += now - timers["mark"]
            on_end(self)
            timers["mark"] = time.perf_counter()

        CurriculumCallback._on_rollout_start = rollout_start
        CurriculumCallback._on_rollout_end = rollout_end
        start, cpu = time.perf_counter(), _cpu_seconds()
        try:
            with run:
                result = trainer.run()
        finally:
            CurriculumCallback._on_rollout_start, CurriculumCallback._on_rollout_end = on_start, on_end
        wall = time.perf_counter() - start
        main_cpu, workers_cpu = (b - a for a, b in zip(cpu, _cpu_seconds(), strict=True))
    return {
        "rate": result.agent_steps / wall,
        "rollout_s": timers["collect_rollouts"],
        "update_s": timers["train"],
        "wall_s": wall,
        "cpu_main_s": main_cpu,
        "cpu_workers_s": workers_cpu,
        "agent_steps": result.agent_steps,
    }


def _cpu_seconds() -> tuple[float, float]:
    """CPU seconds (user + system) used so far by this process and by its ended, waited-for children."""
    me, children = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return me.ru_utime + me.ru_stime, children.ru_utime + children.ru_stime


def run_in(tree: Path | None, level: str, overrides: list[str], steps: int, seed: int) -> dict[str, float]:
    """:func:`train_once` in a fresh process importing the herdctl of ``tree`` (None: this one's)."""
    env = dict(os.environ)
    root = tree if tree is not None else HERE.parent
    env["PYTHONPATH"] = os.pathsep.join([str(root), *filter(None, [env.get("PYTHONPATH")])])
    cmd = [sys.executable, str(Path(__file__).resolve()), "--one", level, "--steps", str(steps)]
    cmd += ["--seed", str(seed), *overrides]
    done = subprocess.run(cmd, env=env, capture_output=True, text=True, check=False)
    lines = [ln for ln in done.stdout.splitlines() if ln.startswith("{")]
    if done.returncode or not lines:
        raise SystemExit(f"error: the run in {root} failed (exit {done.returncode}):\n{done.stderr[-2000:]}")
    return json.loads(lines[-1])


def main(argv: list[str] | None = None) -> dict[str, Any]:
    """Median agent-steps/s per level over ``--repeats`` runs (against ``--baseline``'s, interleaved);
    prints a table and returns the figures."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("items", nargs="*", help="levels and key=value overrides")
    parser.add_argument("--steps", type=int, default=STEPS, help="agent-steps per run")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--baseline", type=Path, help="another herdctl source tree to compare against")
    parser.add_argument("--one", help=argparse.SUPPRESS)  # a single run, its figures as JSON on stdout
    parser.add_argument("--seed", type=int, default=0, help=argparse.SUPPRESS)
    args = parser.parse_intermixed_args([] if argv is None else argv)
    overrides = [a for a in args.items if "=" in a]
    if args.one:
        print(json.dumps(train_once(args.one, overrides, args.steps, args.seed)))
        return {}
    levels = [a for a in args.items if "=" not in a] or list(LEVELS)
    if args.baseline is not None and not (args.baseline / "herdctl" / "__init__.py").is_file():
        raise SystemExit(f"error: --baseline {args.baseline} holds no herdctl package (herdctl/__init__.py)")
    sides = [None] if args.baseline is None else [args.baseline, None]
    runs: dict[tuple[str, Path | None], list[dict[str, float]]] = {}
    for seed in range(args.repeats):
        for level in levels:
            order = sides if seed % 2 == 0 else sides[::-1]  # A B, then B A: drift falls on both
            for tree in order:
                out = run_in(tree, level, overrides, args.steps, seed)
                runs.setdefault((level, tree), []).append(out)
                side = "this tree" if tree is None else str(tree)
                print(
                    f"{level} seed {seed} {side}: {out['rate']:,.0f} agent-steps/s",
                    file=sys.stderr,
                    flush=True,
                )
    title = f"herdctl train throughput, {args.steps:,} agent-steps x {args.repeats} per level"
    title += f" ({' '.join(overrides)})" if overrides else ""
    figures: dict[str, Any] = {}
    rows = []
    for level in levels:
        ours = runs[(level, None)]
        rate = statistics.median(r["rate"] for r in ours)
        share = statistics.median(r["update_s"] / r["wall_s"] for r in ours)
        cpu = _cpu_per_million(ours)
        row = [level, f"{rate:,.0f}", ", ".join(f"{r['rate']:,.0f}" for r in ours), f"{share:.0%}"]
        row.append(f"{cpu[0]:.1f} / {cpu[1]:.1f}")
        figures[level] = {"agent_steps_per_s": rate, "cpu_s_per_million": cpu}
        if args.baseline is not None:
            theirs = runs[(level, args.baseline)]
            base = statistics.median(r["rate"] for r in theirs)
            pairs = [a["rate"] / b["rate"] for a, b in zip(ours, theirs, strict=True)]
            base_cpu = _cpu_per_million(theirs)
            row += [f"{base:,.0f}", ", ".join(f"{r['rate']:,.0f}" for r in theirs)]
            row += [f"{base_cpu[0]:.1f} / {base_cpu[1]:.1f}"]
            row += [f"{rate / base:.2f}x", ", ".join(f"{p:.2f}" for p in pairs)]
            row += [f"{base_cpu[0] / cpu[0]:.2f}x"]
            figures[level].update(
                baseline_agent_steps_per_s=base,
                ratio=rate / base,
                pair_ratios=pairs,
                baseline_cpu_s_per_million=base_cpu,
                cpu_ratio=base_cpu[0] / cpu[0],
            )
        else:
            row += [f"{TARGET:,}", f"{rate / TARGET:.2f}x"]
        rows.append(row)
    columns = ["level", "agent-steps/s (median)", "all repeats", "PPO updates", "CPU s / M (main / all)"]
    if args.baseline is not None:
        columns += [f"baseline {args.baseline}", "baseline repeats", "baseline CPU s / M"]
        columns += ["ratio of medians", "pair ratios", "main CPU ratio"]
        title += ", interleaved with the baseline"
    else:
        columns += ["target", "ratio"]
    print_table(title, columns, rows)
    return figures


def _cpu_per_million(runs: list[dict[str, float]]) -> tuple[float, float]:
    """Medians over ``runs`` of the training process's and of all processes' CPU seconds per million
    agent-steps."""
    main = [r["cpu_main_s"] * 1e6 / r["agent_steps"] for r in runs]
    every = [(r["cpu_main_s"] + r["cpu_workers_s"]) * 1e6 / r["agent_steps"] for r in runs]
    return statistics.median(main), statistics.median(every)


if __name__ == "__main__":
    main(sys.argv[1:])
