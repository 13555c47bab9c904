"""Spawn and checkpoint costs: placing herds of every size (``_place``, one batch at a time up to 100 cows,
blocks against a grid beyond), and what a rollout boundary costs a training run (the state kept for an
interrupt, ``Trainer._capture``), against a rollout and an update of the default config.

Run: ``python benchmarks/bench_spawn.py`` (medians of several repeats; the capture row needs a few minutes
on a 2-core machine, for the default config's 256 worlds).
"""

from __future__ import annotations

import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from common import print_table  # noqa: E402

from herdctl.world.scenario import _place, spawn_half_width  # noqa: E402


def _median_s(run, repeats: int) -> float:
    times = []
    for r in range(repeats):
        start = time.perf_counter()
        run(r)
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def spawn_rows() -> list[tuple[object, ...]]:
    rows = []
    for count, repeats in ((16, 50), (200, 10), (2000, 3), (20000, 1), (100000, 1)):
        half = spawn_half_width(2.0, count, 0.8)
        seconds = _median_s(lambda r, c=count, h=half: _place(np.random.default_rng(r), c, h, 0.8), repeats)
        rows.append((f"{count:,} cows (+-{half:.1f} m, 0.8 m apart)", f"{seconds * 1e3:,.1f} ms", repeats))
    return rows


def capture_rows() -> list[tuple[object, ...]]:
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.logger import Logger

    from herdctl.config.hydra import compose
    from herdctl.tracking import RunFolder
    from herdctl.train.plan import plan_training
    from herdctl.train.trainer import Trainer

    class _Nothing(BaseCallback):
        def _on_step(self) -> bool:
            return True

    plan = plan_training(compose([]))
    with tempfile.TemporaryDirectory() as tmp:
        trainer = Trainer(plan, RunFolder.create(tmp, "bench", plan.config, seed=0))
        try:
            model = trainer.model
            model.set_logger(Logger(None, []))
            callback = _Nothing()
            callback.init_callback(model)
            model._last_obs = trainer.vec.reset()
            model._last_episode_starts = np.ones(trainer.vec.num_envs, dtype=bool)
            rollout = _median_s(
                lambda r: model.collect_rollouts(trainer.vec, callback, model.rollout_buffer, model.n_steps),
                3,
            )
            update = _median_s(lambda r: model.train(), 1)
            capture = _median_s(lambda r: trainer._capture(), 15)
        finally:
            trainer.herding.close()
    cycle = rollout + update
    return [
        ("a rollout (32 steps x 3,072 slots)", f"{rollout * 1e3:,.0f} ms", 3),
        ("a PPO update", f"{update * 1e3:,.0f} ms", 1),
        ("a rollout boundary's capture", f"{capture * 1e3:,.2f} ms ({capture / cycle:.2%} of a cycle)", 15),
    ]


def main() -> None:
    print_table("spawn: _place, median", ("what", "time", "repeats"), spawn_rows())
    print_table("rollout boundary, default config, median", ("what", "time", "repeats"), capture_rows())


if __name__ == "__main__":
    main()
