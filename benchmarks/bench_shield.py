"""Benchmark: the safety shield (herdctl.world.shield), its cost in the training env and its two solvers.

1. The training environment (the default ring setup's world and rewards, one process, 256 worlds x 12
   drone slots, global state in the observation, as the trainer steps it) under ``shield=off``, ``drones``
   and ``full``: with uniform random actions in [-1, 1] (the same sequence for each; the drones cluster
   near their spawn, where the shield works hardest), and with the CBF herder's commands once the drones
   ring the herd (the herder's own time not counted). The three are timed in turns, ``repeats`` times (the
   machine is shared: a drifting load drifts for all), and the medians compared as ratios to ``off``.
   Target (issue 15): ``full`` at most 1.2x ``off``. Also the shield's work per step: drones whose command
   broke a barrier (and went to the QP) and infeasible ones. ``drones`` and ``full`` run the default path,
   the compiled per-drone loop (``herdctl.world.shield_kernel``); ``drones (batched)`` and ``full (batched)``
   the same presets on the batched NumPy path (``Shield.filter_batched``, the same results bit for bit: the
   path before the loop), in the same turns.
2. The batched QP solvers on the very problems the shield sent to its solver (``shield=full`` on the batched
   path; the compiled loop solves the same problems inside its one call), for two workloads:
   the training env of table 1 (random actions, hundreds of drones a step, few barriers each) and the rush
   controller at 12 drones pressing into the herd (every drone's QP active, many barriers, a quarter
   infeasible): ``exact`` (exact enumeration, batched in NumPy) against ``daqp`` (one C call per problem,
   the bounds as 32-gons), in turns, microseconds per problem, and their largest disagreement (the polygons
   cut the discs by up to 0.5 %, which moves the answer more where a barrier cuts a thin sliver off a disc).

3. With ``--against REV`` (a git revision, e.g. ``main``; repeatable): table 1 also times that revision's
   shield (its compiled loop and fallback, ``git show``-loaded beside this tree's) as ``drones (REV)`` and
   ``full (REV)``, and a third table times ``Shield.filter`` alone, this tree's against the revision's, on
   the same recorded inputs (the training env under random actions, rush at 12 drones in the herd), in
   turns: the shield's own time without the env's noise around it.

Run: ``.venv/bin/python benchmarks/bench_shield.py [--repeats N] [--steps N] [--against REV] [--no-batched]
[--no-solvers]`` (or ``main()``).
"""

from __future__ import annotations

import argparse
import dataclasses
import importlib.util
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from types import ModuleType
from typing import TypeVar

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from common import print_table  # noqa: E402
from profile_shield import record_filter_calls, rush_calls  # noqa: E402

from herdctl.config.hydra import compose  # noqa: E402
from herdctl.config.schema import world_config
from herdctl.control import CBFController, RushController  # noqa: E402
from herdctl.env import HerdingVecEnv  # noqa: E402
from herdctl.env.config import env_config  # noqa: E402
from herdctl.world import HerdingWorld  # noqa: E402
from herdctl.world.shield import BarrierRows, Shield  # noqa: E402

SHIELDS = ("off", "drones", "full")
BATCHED = " (batched)"  # the suffix of a preset run on Shield.filter_batched, the NumPy reference path
T = TypeVar("T")
_AGAINST: dict[str, type] = {}  # " (<revision>)": that revision's Shield class (--against)
TARGET_RATIO = 1.2  # full / off step time (issue 15)


def _shield_of(env: HerdingVecEnv) -> list[Shield]:
    """The shield of a one-process env's world (none with ``shield=off``)."""
    shield = env.core.world.shield
    return [] if shield is None else [shield]


def _load(name: str, path: Path) -> ModuleType:
    spec = importlib.util.spec_from_file_location(name, path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    return module


def shield_at(revision: str) -> type:
    """The ``Shield`` class of ``revision`` (a git revision of this repository): its ``shield.py`` and
    ``shield_kernel.py`` (``git show``), loaded as modules of their own beside this tree's, the rest of
    herdctl (barriers, qp) this tree's. For timing that revision's compiled loop and fallback in the same
    turns as this tree's."""
    root = Path(__file__).resolve().parent.parent
    folder = Path(tempfile.mkdtemp(prefix="bench_shield_"))
    tag = "".join(c if c.isalnum() else "_" for c in revision)
    modules = {}
    for stem in ("shield_kernel", "shield"):
        source = subprocess.run(
            ["git", "-C", str(root), "show", f"{revision}:herdctl/world/{stem}.py"],
            check=True,
            capture_output=True,
            text=True,
        ).stdout
        path = folder / f"{stem}_at_{tag}.py"
        path.write_text(source)
        modules[stem] = _load(f"_bench_{stem}_at_{tag}", path)
    kernel = modules["shield_kernel"]
    modules["shield"]._kernel = lambda: kernel  # that revision's loop, not this tree's
    return modules["shield"].Shield


def _env(name: str, n_worlds: int) -> HerdingVecEnv:
    """The training env of shield preset ``name``; with the :data:`BATCHED` suffix its shield runs the
    batched NumPy path (the same results, the path before the compiled loop), with a suffix of
    :data:`_AGAINST` that revision's shield."""
    preset, _, suffix = name.partition(" ")
    config = env_config(compose([f"shield={preset}"]))
    env = HerdingVecEnv(config, n_worlds, seed=0, global_state_in_obs=True, processes=1)
    world = env.core.world
    if f" {suffix}" in _AGAINST and world.shield is not None:
        drone, cows = config.world.env.drone, config.world.env.cattle.max_speed
        world.shield = _AGAINST[f" {suffix}"](config.world.shield, drone, cows)
    for shield in _shield_of(env):
        if name.endswith(BATCHED) and hasattr(shield, "filter_batched"):
            shield.filter = shield.filter_batched  # type: ignore[method-assign]
    return env


def env_step_times(
    n_worlds: int, steps: int, repeats: int, herder: bool = False, batched: bool = True
) -> dict[str, dict[str, float]]:
    """Median seconds per step of the training env under each shield, and the shield's work per step.

    Actions are uniform random in [-1, 1], or with ``herder`` the CBF herder's commands after 10 s of
    herding (the drones round the herd, as a trained policy flies them); the herder's own time is not
    counted. With ``batched``, ``drones`` and ``full`` also run on the batched NumPy path, in the same
    turns (a source tree without the compiled loop runs its only path twice)."""
    names = SHIELDS + ((f"drones{BATCHED}", f"full{BATCHED}") if batched else ())
    names += tuple(f"{preset}{suffix}" for suffix in _AGAINST for preset in SHIELDS[1:])
    envs = {name: _env(name, n_worlds) for name in names}
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1.0, 1.0, size=(steps, envs["off"].num_envs, 2)).astype(np.float32)
    herders = {name: CBFController() for name in envs}
    times: dict[str, list[float]] = {name: [] for name in envs}

    def act(name: str, env: HerdingVecEnv, k: int) -> np.ndarray:
        if not herder:
            return actions[k]
        world = env.core.world
        return (herders[name].act(world) / world.config.env.drone.max_speed).reshape(-1, 2)

    try:
        for name, env in envs.items():
            env.reset()
            herders[name].reset(env.core.world)
            for k in range(600 if herder else 20):  # warm-up: 10 s of herding, or 20 random steps
                env.step(act(name, env, k % steps))
            for shield in _shield_of(env):
                shield.problems = shield.solved = shield.infeasible = 0
        for _ in range(repeats):
            for name, env in envs.items():
                elapsed = 0.0
                for k in range(steps):
                    a = act(name, env, k)
                    start = time.perf_counter()
                    env.step(a)
                    elapsed += time.perf_counter() - start
                times[name].append(elapsed)
        # Episodes under each shield drift apart; the repeats all continue from where the last one ended.
        out = {}
        for name, env in envs.items():
            shields = _shield_of(env)
            total = steps * repeats
            out[name] = {
                "step_s": statistics.median(times[name]) / steps,
                "solved": sum(s.solved for s in shields) / total,
                "infeasible": sum(s.infeasible for s in shields) / total,
                "flying": sum(s.problems for s in shields) / total,
            }
        return out
    finally:
        for env in envs.values():
            env.close()


class _Recorder:
    """Wraps a shield's ``solve`` to keep every problem batch it is given."""

    def __init__(self, shield: Shield) -> None:
        self.problems: list[tuple[np.ndarray, np.ndarray, BarrierRows]] = []
        self._solve = shield.solve
        shield.solve = self.solve  # type: ignore[method-assign]

    def solve(self, u_ref: np.ndarray, vel: np.ndarray, rows: BarrierRows) -> tuple[np.ndarray, np.ndarray]:
        if len(u_ref):
            self.problems.append((u_ref.copy(), vel.copy(), rows))
        return self._solve(u_ref, vel, rows)


Problems = list[tuple[np.ndarray, np.ndarray, BarrierRows]]


def _after_random_steps(name: str, n_worlds: int, steps: int, record: Callable[[Shield], T]) -> T:
    """Step the training env of shield ``name`` 20 steps of uniform random actions, hand its shield to
    ``record``, step ``steps`` more; returns what ``record`` returned (a recorder, filled by then)."""
    env = _env(name, n_worlds)
    try:
        rng = np.random.default_rng(1)
        env.reset()
        for _ in range(20):
            env.step(rng.uniform(-1.0, 1.0, size=(env.num_envs, 2)).astype(np.float32))
        kept = record(_shield_of(env)[0])
        for _ in range(steps):
            env.step(rng.uniform(-1.0, 1.0, size=(env.num_envs, 2)).astype(np.float32))
        return kept
    finally:
        env.close()


def training_problems(n_worlds: int, steps: int) -> Problems:
    """The QP batches ``shield=full`` poses in the training env under random actions (as table 1)."""
    return _after_random_steps(f"full{BATCHED}", n_worlds, steps, _Recorder).problems


def rush_problems(steps: int) -> Problems:
    """The QP batches of ``shield=full`` against rush at 12 drones (16 worlds), once in the herd."""
    config = world_config(compose(["shield=full", "drones.min=12", "drones.max=12"]))
    world = HerdingWorld(config, 16, seed=0)
    if hasattr(world.shield, "filter_batched"):  # the batched path hands its problems to Shield.solve
        world.shield.filter = world.shield.filter_batched  # type: ignore[union-attr,method-assign]
    world.reset(drone_counts=12)
    rush = RushController()
    for _ in range(300):  # 5 s: the drones are in the herd and pressing on each other
        world.step(rush.act(world))
    assert world.shield is not None
    recorder = _Recorder(world.shield)
    for _ in range(steps):
        world.step(rush.act(world))
    return recorder.problems


def solver_times(problems: Problems, repeats: int) -> dict[str, dict[str, float]]:
    """Microseconds per problem of each solver over ``problems`` (median of the repeats, in turns), and
    the largest distance between their solutions where both found one."""
    config = world_config(compose(["shield=full"]))
    shields = {
        name: Shield(dataclasses.replace(config.shield, solver=name), config.env.drone, 0.2)
        for name in ("exact", "daqp")
    }
    count = sum(len(p[0]) for p in problems)
    times: dict[str, list[float]] = {name: [] for name in shields}
    for _ in range(repeats):
        for name, shield in shields.items():
            start = time.perf_counter()
            for u_ref, vel, rows in problems:
                shield.solve(u_ref, vel, rows)
            times[name].append(time.perf_counter() - start)
    gap, infeasible = 0.0, {name: 0 for name in shields}
    for u_ref, vel, rows in problems:
        (u_n, ok_n), (u_d, ok_d) = (shields[n].solve(u_ref, vel, rows) for n in ("exact", "daqp"))
        both = ok_n & ok_d
        if both.any():
            gap = max(gap, float(np.abs(u_n[both] - u_d[both]).max()))
        infeasible["exact"] += int((~ok_n).sum())
        infeasible["daqp"] += int((~ok_d).sum())
    return {
        name: {
            "us": 1e6 * statistics.median(t) / count,
            "problems": count,
            "infeasible": infeasible[name],
            "gap": gap,
        }
        for name, t in times.items()
    }


Call = tuple[np.ndarray, ...]  # the arguments of one Shield.filter call


def filter_inputs(n_worlds: int, steps: int) -> dict[str, list[Call]]:
    """The inputs of ``steps`` ``Shield.filter`` calls of ``shield=full`` in the training env (random
    actions, after 20 steps) and against rush at 12 drones in the herd (16 worlds, after 5 s)."""
    training = _after_random_steps("full", n_worlds, steps, record_filter_calls)
    return {
        "training env, random actions": training,
        "rush, 12 drones in the herd": rush_calls("full", steps),
    }


def filter_times(inputs: dict[str, list[Call]], repeats: int) -> dict[str, dict[str, float]]:
    """Milliseconds per call of ``Shield.filter`` alone (``shield=full``, ``solver=exact``) on the recorded
    ``inputs``, this tree's and each :data:`_AGAINST` revision's, in turns (median of ``repeats``), with
    the infeasible drones per call."""
    config = world_config(compose(["shield=full"]))
    classes = {"this tree": Shield, **{suffix.strip(" ()"): cls for suffix, cls in _AGAINST.items()}}
    out: dict[str, dict[str, float]] = {}
    for label, calls in inputs.items():
        shields = {
            name: cls(config.shield, config.env.drone, config.env.cattle.max_speed)
            for name, cls in classes.items()
        }
        for shield in shields.values():
            shield.filter(*calls[0])  # compiled (or loaded from the cache) before the clock runs
            shield.infeasible = 0
        times: dict[str, list[float]] = {name: [] for name in shields}
        for _ in range(repeats):
            for name, shield in shields.items():
                start = time.perf_counter()
                for call in calls:
                    shield.filter(*call)
                times[name].append((time.perf_counter() - start) / len(calls))
        for name, shield in shields.items():
            out[f"{label}/{name}"] = {
                "ms": 1e3 * statistics.median(times[name]),
                "infeasible": shield.infeasible / (repeats * len(calls)),
            }
    return out


def main(
    repeats: int = 15,
    steps: int = 20,
    n_worlds: int = 256,
    batched: bool = True,
    against: tuple[str, ...] = (),
    solvers: bool = True,
) -> dict[str, float]:
    """Both tables (the second unless ``solvers`` is False); with ``against``, table 1 also times those
    git revisions' shields (their compiled loop and fallback) as ``<preset> (<revision>)``, in the same
    turns. Returns ``{"<shield>/<actions>/ratio": step time / off's, "<solver>/<calls>/us": per
    problem}``."""
    _AGAINST.clear()
    _AGAINST.update({f" ({revision})": shield_at(revision) for revision in against})
    result: dict[str, float] = {}
    for herder in (False, True):
        env = env_step_times(n_worlds, steps, repeats, herder=herder, batched=batched)
        off = env["off"]["step_s"]
        rows = []
        for name, r in env.items():
            ratio = r["step_s"] / off
            met = "met" if ratio <= TARGET_RATIO else "NOT met"
            rows.append(
                (
                    name,
                    f"{1e3 * r['step_s']:.2f}",
                    f"{n_worlds * 12 / r['step_s']:,.0f}",
                    f"{ratio:.2f}x",
                    f"{r['solved']:.0f} / {r['flying']:.0f}" if name != "off" else "-",
                    f"{r['infeasible']:.1f}" if name != "off" else "-",
                    f"<= {TARGET_RATIO}x: {met}" if name.startswith("full") else "-",
                )
            )
            result[f"{name}/{'herding' if herder else 'random'}/ratio"] = ratio
        what = "the CBF herder's commands, 10 s into herding" if herder else "random actions"
        print_table(
            f"bench_shield: training env (ring setup), {n_worlds} worlds x 12 slots, {what}, one process, "
            f"median of {repeats} x {steps} steps, interleaved",
            (
                "shield",
                "ms/step",
                "agent-steps/s",
                "vs off",
                "QPs / flying drones per step",
                "infeasible",
                "target",
            ),
            rows,
        )
    if _AGAINST:
        timed = filter_times(filter_inputs(n_worlds, steps), repeats)
        rows = []
        for key, r in timed.items():
            label, name = key.split("/")
            base = timed[f"{label}/this tree"]["ms"]
            rows.append((label, name, f"{r['ms']:.2f}", f"{r['ms'] / base:.2f}x", f"{r['infeasible']:.1f}"))
            result[f"filter/{key}/ms"] = r["ms"]
        print_table(
            f"bench_shield: Shield.filter alone (shield=full, solver=exact) on {steps} recorded calls, "
            f"median of {repeats}, interleaved",
            ("workload", "shield", "ms/call", "vs this tree", "infeasible drones per call"),
            rows,
        )
    if not solvers:
        return result
    rows = []
    result_solvers: dict[str, float] = {}
    workloads = (
        ("training env, random actions", training_problems(n_worlds, steps=20)),
        ("rush, 12 drones in the herd", rush_problems(steps=60)),
    )
    for label, batch in workloads:
        solvers = solver_times(batch, repeats)
        numpy_us = solvers["exact"]["us"]
        size = solvers["exact"]["problems"] / len(batch)
        for name, r in solvers.items():
            rows.append(
                (
                    label,
                    f"{r['problems']:,} in {len(batch):,} calls ({size:.0f} a call)",
                    name,
                    f"{r['us']:.2f}",
                    f"{r['us'] / numpy_us:.2f}x",
                    r["infeasible"],
                    f"{r['gap']:.4f}",
                )
            )
            result_solvers[f"{name}/{label.split(',')[0]}/us"] = r["us"]
    print_table(
        f"bench_shield: the QP solvers on the problems shield=full posed, median of {repeats}, interleaved",
        ("workload", "problems", "solver", "us/problem", "vs exact", "infeasible", "max |u_ex - u_daqp| m/s"),
        rows,
    )
    result.update(result_solvers)
    return result


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=15, help="turns of each shield (default 15)")
    parser.add_argument("--steps", type=int, default=20, help="env steps per turn (default 20)")
    parser.add_argument(
        "--against",
        action="append",
        default=[],
        metavar="REV",
        help="also time this git revision's shield (its loop and fallback) in the same turns; repeatable",
    )
    parser.add_argument("--no-batched", action="store_true", help="leave out the batched NumPy rows")
    parser.add_argument(
        "--no-solvers", action="store_true", help="leave out the second table (the QP solvers)"
    )
    args = parser.parse_args()
    main(
        repeats=args.repeats,
        steps=args.steps,
        batched=not args.no_batched,
        against=tuple(args.against),
        solvers=not args.no_solvers,
    )
