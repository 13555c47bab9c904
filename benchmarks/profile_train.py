"""Where one curriculum level's wall time goes (issue 20): env step, actor, critic, update, logging, resets.

Trains one level of the default config (as ``bench_train.py`` does: a fixed number of agent-steps in a
temporary run folder, checkpoints and MCAP log included) with timers wrapped around the functions that do
the work, and prints one table per level: seconds, share of the wall time and milliseconds per rollout step
(one step of every world). Times are exclusive: a function's time leaves out the timed functions it calls
(the critic's pass inside the time-limit bootstrap counts as critic, not bootstrap). "other" rows are what
is left of a phase: Python glue, copies, small tensor operations.

The environment's worker process (``algo.env_processes=2``) is timed too: the timers are installed before
it forks, and it reports its totals before it closes. Its step runs while this process works, so its rows
are not part of the wall time; "env: wait for the worker" is the time this process waited for it.

The timers cost about a microsecond a call, a few hundred calls per rollout step: well under 1 %.

Run: ``.venv/bin/python benchmarks/profile_train.py [level ...] [overrides ...] [--steps N]``; default the
levels ``formation-1`` and ``herding-1``, 1,000,000 agent-steps each. It imports whichever herdctl is first
on ``PYTHONPATH``, so the same script profiles an older source tree.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections import defaultdict
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))
import torch as th  # noqa: E402
from bench_train import STEPS, level_plan  # noqa: E402
from common import print_table  # noqa: E402

from herdctl.tracking import RunFolder  # noqa: E402

LEVELS = ("formation-1", "herding-1")


class Timers:
    """Exclusive wall-time totals of wrapped functions: a wrapped call's time leaves out the wrapped calls it
    makes (their time goes to their own labels)."""

    def __init__(self, clock: Callable[[], float] = time.perf_counter) -> None:
        self.clock = clock
        self.totals: dict[str, float] = defaultdict(float)
        self.calls: dict[str, int] = defaultdict(int)
        self._stack: list[list[float]] = []  # per open call: [start, time spent in timed callees]
        self._undo: list[tuple[Any, str, Any]] = []

    def enter(self) -> None:
        self._stack.append([self.clock(), 0.0])

    def leave(self, label: str) -> None:
        start, inner = self._stack.pop()
        elapsed = self.clock() - start
        self.totals[label] += elapsed - inner
        self.calls[label] += 1
        if self._stack:
            self._stack[-1][1] += elapsed

    def wrap(self, owner: Any, name: str, label: str) -> None:
        """Time ``owner.name`` (a class's method or an object's attribute) as ``label``; a missing one is
        skipped, so that older source trees can be profiled."""
        original = getattr(owner, name, None)
        if original is None:
            return
        timers = self

        def timed(*args: Any, **kwargs: Any) -> Any:
            timers.enter()
            try:
                return original(*args, **kwargs)
            finally:
                timers.leave(label)

        self._undo.append((owner, name, owner.__dict__.get(name) if isinstance(owner, type) else original))
        setattr(owner, name, timed)

    def wrap_generator(self, owner: type, name: str, label: str) -> None:
        """Time each item of the generator method ``owner.name`` (the minibatch gather)."""
        original = getattr(owner, name, None)
        if original is None:
            return
        timers = self

        def timed(*args: Any, **kwargs: Any) -> Iterator[Any]:
            items = original(*args, **kwargs)
            while True:
                timers.enter()
                try:
                    item = next(items)
                except StopIteration:
                    return
                finally:
                    timers.leave(label)
                yield item

        self._undo.append((owner, name, owner.__dict__.get(name) if isinstance(owner, type) else original))
        setattr(owner, name, timed)

    def restore(self) -> None:
        for owner, name, original in reversed(self._undo):
            if original is None:  # inherited: the wrapper shadowed the base class's
                delattr(owner, name)
            else:
                setattr(owner, name, original)
        self._undo.clear()


def install(timers: Timers) -> None:
    """Wrap the functions of one training step (in classes, so that forked workers inherit them)."""
    from stable_baselines3.common.buffers import RolloutBuffer

    from herdctl.env import shards, vec_env
    from herdctl.env.core import HerdingEnvCore
    from herdctl.train import buffer, normalize, policy, ppo, trainer

    plan: list[tuple[Any, str, str]] = [
        (ppo.HerdingPPO, "collect_rollouts", "rollout: other (loop, copies, tensors)"),
        (policy.SharedActorCentralCriticPolicy, "act", "rollout: actor"),
        (policy.SharedActorCentralCriticPolicy, "predict_values", "rollout: critic"),
        (policy.SharedActorCentralCriticPolicy, "predict_values_shared", "rollout: critic"),
        (ppo.HerdingPPO, "_bootstrap_time_limits", "rollout: time-limit bootstrap"),
        (vec_env.HerdingVecEnv, "step_async", "env: hand actions to the worker"),
        (vec_env.HerdingVecEnv, "step_wait", "env: other"),
        (vec_env.HerdingVecEnv, "_merge", "env: merge shards, infos"),
        (shards.EnvShard, "step", "env: shard step, other"),
        (HerdingEnvCore, "step", "env: world, observations, rewards"),
        (HerdingEnvCore, "reset", "env: resets"),
        (HerdingEnvCore, "global_state", "env: global state"),
        (shards.EnvShard, "_compose", "env: slot observations"),
        (shards.EnvShard, "_snapshot", "env: resets"),
        (shards.RemoteShard, "receive", "env: wait for the worker"),
        (normalize.ReturnNormalizer, "step_wait", "rollout: return normaliser"),
        (buffer.MaskedRolloutBuffer, "add", "rollout: buffer add"),
        (getattr(buffer, "WorldStepRolloutBuffer", None), "add", "rollout: buffer add"),
        (RolloutBuffer, "compute_returns_and_advantage", "rollout: GAE"),
        (trainer.CurriculumCallback, "_on_step", "logging: per-step bookkeeping"),
        (trainer.CurriculumCallback, "_on_rollout_end", "logging: per-update metrics"),
        (trainer.Trainer, "save", "checkpoints"),  # older trees
        (trainer.Trainer, "write", "checkpoints"),
        (ppo.HerdingPPO, "train", "update: other (losses, logging)"),
        (policy.SharedActorCentralCriticPolicy, "evaluate_actions", "update: forward"),
        (policy.SharedActorCentralCriticPolicy, "evaluate_actions_shared", "update: forward"),
        (th.Tensor, "backward", "update: backward"),
        (th.nn.utils, "clip_grad_norm_", "update: gradient clipping"),
    ]
    for owner, name, label in plan:
        if owner is not None:
            timers.wrap(owner, name, label)
    timers.wrap_generator(buffer.MaskedRolloutBuffer, "get", "update: minibatch gather")
    if hasattr(buffer, "WorldStepRolloutBuffer"):
        timers.wrap_generator(buffer.WorldStepRolloutBuffer, "world_step_batches", "update: minibatch gather")

    # Worker totals: asked for before the environment closes (a method the worker's shard answers).
    def profile_totals(self: Any) -> dict[str, float]:
        return dict(timers.totals)

    shards.EnvShard.profile_totals = profile_totals  # type: ignore[attr-defined]
    close = vec_env.HerdingVecEnv.close

    def close_and_collect(self: Any) -> None:
        if not getattr(self, "_closed", True):
            for shard in self._shards[1:]:
                for label, seconds in shard.call("profile_totals").items():
                    if label.startswith("env:"):
                        timers.worker[label] += seconds
        close(self)

    timers._undo.append((vec_env.HerdingVecEnv, "close", close))
    vec_env.HerdingVecEnv.close = close_and_collect  # type: ignore[method-assign]


def profile_level(level: str, overrides: list[str], steps: int, clock: str = "wall") -> dict[str, Any]:
    """Train ``level`` for ``steps`` agent-steps under the timers; totals, wall time, rollout steps.

    ``clock="cpu"`` times with each thread's CPU time instead of the wall clock: on a machine shared with
    other work, time spent waiting for a core then counts nowhere (use it with ``algo.torch_threads=1``:
    torch's other threads are not this thread).
    """
    import tempfile

    from herdctl.train.trainer import Trainer

    plan = level_plan(level, overrides, steps, 0)
    timers = Timers(time.thread_time if clock == "cpu" else time.perf_counter)
    timers.worker = defaultdict(float)  # type: ignore[attr-defined]
    install(timers)
    try:
        with tempfile.TemporaryDirectory() as tmp:
            run = RunFolder.create(tmp, "profile", plan.config, seed=0)
            trainer = Trainer(plan, run)
            opt = trainer.model.policy.optimizer
            timers.wrap(opt, "step", "update: optimizer step")
            timers.wrap(opt, "zero_grad", "update: optimizer step")
            start, cpu = time.perf_counter(), time.thread_time()
            with run:
                result = trainer.run()
            wall = (time.perf_counter() - start) if clock == "wall" else (time.thread_time() - cpu)
    finally:
        timers.restore()
    return {
        "level": level,
        "clock": clock,
        "totals": dict(timers.totals),
        "worker": dict(timers.worker),  # type: ignore[attr-defined]
        "wall_s": wall,
        "agent_steps": result.agent_steps,
        "rollout_steps": timers.calls.get("env: other", 0),
        "worlds": plan.algo.n_worlds,
    }


def print_profile(p: dict[str, Any]) -> None:
    wall, n = p["wall_s"], max(p["rollout_steps"], 1)
    totals = dict(p["totals"])
    timed = sum(totals.values())
    totals["setup, teardown (worker start, run folder)"] = max(wall - timed, 0.0)
    order = ["rollout", "env", "logging", "checkpoints", "update", "setup"]
    rows = sorted(totals.items(), key=lambda kv: (order.index(kv[0].split(":")[0].split(",")[0]), -kv[1]))
    table = [[label, f"{s:.2f}", f"{s / wall:.1%}", f"{1e3 * s / n:.2f}"] for label, s in rows]
    for phase in ("rollout", "env", "update"):
        s = sum(v for k, v in totals.items() if k.startswith(phase))
        table.append([f"= {phase}, all", f"{s:.2f}", f"{s / wall:.1%}", f"{1e3 * s / n:.2f}"])
    for label, s in sorted(p["worker"].items(), key=lambda kv: -kv[1]):
        table.append([f"worker process: {label}", f"{s:.2f}", "(beside)", f"{1e3 * s / n:.2f}"])
    print_table(
        f"where the {'wall' if p['clock'] == 'wall' else 'CPU'} time goes: level {p['level']}, "
        f"{p['agent_steps']:,} agent-steps in {wall:.1f} s ({p['agent_steps'] / wall:,.0f}/s), "
        f"{n:,} rollout steps of {p['worlds']} worlds",
        ["what", "s", "of all", "ms per rollout step"],
        table,
    )


def main(argv: list[str] | None = None) -> list[dict[str, Any]]:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("items", nargs="*", help="levels and key=value overrides")
    parser.add_argument("--steps", type=int, default=STEPS // 2, help="agent-steps per level")
    parser.add_argument(
        "--clock",
        choices=("wall", "cpu"),
        default="wall",
        help="cpu: this thread's CPU time (shared machines)",
    )
    args = parser.parse_intermixed_args([] if argv is None else argv)
    levels = [a for a in args.items if "=" not in a] or list(LEVELS)
    overrides = [a for a in args.items if "=" in a]
    out = []
    for level in levels:
        p = profile_level(level, overrides, args.steps, args.clock)
        print_profile(p)
        out.append(p)
    return out


if __name__ == "__main__":
    main(sys.argv[1:])
