"""Training throughput (issue 5): agent-steps per second of ``herdctl train``, end to end.

One curriculum level of the default config (``herding-1`` unless told: 4-12 drones, 80 s episodes, the
level the budget is mostly spent on), trained for a fixed number of agent-steps in a temporary run folder:
rollouts, PPO updates, episode bookkeeping, checkpoints and the MCAP log all count. Agent-steps are steps of
drones that fly (padded drone slots do not count, though they cost). The split between rollout collection
and PPO updates is timed around SB3's ``collect_rollouts`` and ``train``.

Run: ``make bench`` or ``.venv/bin/python benchmarks/bench_train.py [level] [overrides...]``. Target on the
2-core reference machine, with nothing else running: at least 60,000 agent-steps/s, median of 3 repeats.
"""

from __future__ import annotations

import dataclasses
import statistics
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import print_table  # noqa: E402

from herdctl.configuration import compose  # noqa: E402
from herdctl.tracking import RunFolder  # noqa: E402
from herdctl.train.trainer import CurriculumCallback, Trainer, plan_training  # noqa: E402

TARGET = 60_000  # agent-steps/s
STEPS = 2_000_000  # agent-steps per repeat


def train_once(level: str, overrides: list[str], steps: int, seed: int) -> dict[str, float]:
    """One level for ``steps`` agent-steps; ``{rate, rollout_s, update_s, wall_s}``."""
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
    plan = dataclasses.replace(
        plan,
        curriculum=dataclasses.replace(plan.curriculum, levels=(lv,), start_level=0),
        tasks=(plan.tasks[k],),
    )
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
        start = time.perf_counter()
        try:
            with run:
                result = trainer.run()
        finally:
            CurriculumCallback._on_rollout_start, CurriculumCallback._on_rollout_end = on_start, on_end
        wall = time.perf_counter() - start
    return {
        "rate": result.agent_steps / wall,
        "rollout_s": timers["collect_rollouts"],
        "update_s": timers["train"],
        "wall_s": wall,
    }


def main(level: str = "herding-1", overrides: list[str] | None = None, repeats: int = 3) -> dict[str, float]:
    """Median agent-steps/s over ``repeats`` runs; prints a table."""
    overrides = list(overrides or [])
    runs = [train_once(level, overrides, STEPS, seed) for seed in range(repeats)]
    rate = statistics.median(r["rate"] for r in runs)
    rollout = statistics.median(r["rollout_s"] / r["wall_s"] for r in runs)
    update = statistics.median(r["update_s"] / r["wall_s"] for r in runs)
    print_table(
        f"herdctl train throughput, level {level}, {STEPS:,} agent-steps x {repeats}"
        + (f" ({' '.join(overrides)})" if overrides else ""),
        ["agent-steps/s (median)", "all repeats", "rollouts", "PPO updates", "target", "ratio"],
        [
            [
                f"{rate:,.0f}",
                ", ".join(f"{r['rate']:,.0f}" for r in runs),
                f"{rollout:.0%} of wall",
                f"{update:.0%} of wall",
                f"{TARGET:,}",
                f"{rate / TARGET:.2f}x",
            ]
        ],
    )
    return {"agent_steps_per_s": rate}


if __name__ == "__main__":
    args = sys.argv[1:]
    chosen = args[0] if args and "=" not in args[0] else "herding-1"
    main(chosen, [a for a in args if "=" in a])
