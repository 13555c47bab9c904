"""What the authors' PPO settings cost here (issue 13): agent-steps/s of ``+experiment=paper``, end to end,
with the authors' settings mapped onto herdctl's per-drone samples (``algo=authors``) against herdctl's
default PPO (``algo=ppo``) and the nearest variants, interleaved (A, B, C, A, B, C, ...) in one sitting.

One curriculum level (``herding-1`` unless told: 4-12 drones, 80 s episodes, where the paper's budget is
mostly spent), trained for a fixed number of agent-steps in a temporary run folder, as in
``bench_train.py``. A rollout of the authors' mapping is 24 worlds x 2048 steps (about 393,000 agent-steps
at 8 drones); to keep a repeat short, the ``n_steps`` of the variants with long rollouts (those of the
authors' mapping) is divided by ``--rollout-divisor`` (default 8), down to 24 steps. Collection and update
both scale with ``n_steps`` (the update's minibatches are a fixed size), so agent-steps/s are those of the
full rollout, less a fixed per-update cost that the divisor makes a little larger (against these variants).
herdctl's default (32 steps) is run as it is.

Run: ``.venv/bin/python benchmarks/bench_paper_ppo.py [--level L] [--repeats N] [--steps N]
[--rollout-divisor N] [overrides for every variant...]``, e.g. ``algo.torch_threads=1 algo.env_processes=1``
on a shared machine. Prints the medians, each variant's ratio to ``algo=ppo``, and the wall time the paper
curriculum's whole budget would take at that rate.
"""

from __future__ import annotations

import argparse
import statistics
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_train import train_once  # noqa: E402
from common import print_table  # noqa: E402

from herdctl.config.hydra import compose  # noqa: E402
from herdctl.train.plan import plan_training  # noqa: E402

# (name, overrides, n_steps of the full-size variant)
VARIANTS: tuple[tuple[str, tuple[str, ...], int], ...] = (
    ("algo=ppo (herdctl default)", ("algo=ppo",), 32),
    ("algo=authors (24 worlds x 2048, batch 512, 10 epochs)", ("algo=authors",), 2048),
    (
        "algo=authors, 256 worlds x 192 steps (same world-steps a rollout)",
        ("algo=authors", "algo.n_worlds=256"),
        192,
    ),
    (
        "algo=authors, 256 worlds x 192 steps, batch 4096",
        ("algo=authors", "algo.n_worlds=256", "algo.batch_size=4096"),
        192,
    ),
)


def budget(overrides: list[str]) -> int:
    """The paper curriculum's whole step budget, agent-steps."""
    plan = plan_training(compose(["+experiment=paper", *overrides]))
    return sum(level.promotion.max_timesteps for level in plan.curriculum.levels)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--level", default="herding-1")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--steps", type=int, default=150_000, help="agent-steps per repeat")
    parser.add_argument("--rollout-divisor", type=int, default=8)
    parser.add_argument("overrides", nargs="*", help="added to every variant, e.g. algo.torch_threads=1")
    args = parser.parse_args()
    runs: dict[str, list[dict[str, float]]] = {name: [] for name, _, _ in VARIANTS}
    for repeat in range(args.repeats):
        for name, overrides, n_steps in VARIANTS:
            steps = n_steps if n_steps <= 32 else max(24, n_steps // args.rollout_divisor)
            result = train_once(
                args.level,
                ["+experiment=paper", *overrides, f"algo.n_steps={steps}", *args.overrides],
                args.steps,
                repeat,
            )
            runs[name].append(result)
            print(f"repeat {repeat} {name}: {result['rate']:,.0f} agent-steps/s", flush=True)
    total = budget([])
    base = statistics.median(r["rate"] for r in runs[VARIANTS[0][0]])
    rows = []
    for name, _, _ in VARIANTS:
        rate = statistics.median(r["rate"] for r in runs[name])
        update = statistics.median(r["update_s"] / r["wall_s"] for r in runs[name])
        rows.append(
            [
                name,
                f"{rate:,.0f}",
                ", ".join(f"{r['rate']:,.0f}" for r in runs[name]),
                f"{update:.0%}",
                f"{rate / base:.2f}x",
                f"{total / rate / 3600:.1f} h",
            ]
        )
    print_table(
        f"+experiment=paper, level {args.level}, {args.steps:,} agent-steps x {args.repeats}, "
        f"n_steps / {args.rollout_divisor} {' '.join(args.overrides)}",
        [
            "variant",
            "agent-steps/s (median)",
            "all repeats",
            "PPO updates",
            "vs algo=ppo",
            f"{total:,} steps",
        ],
        rows,
    )


if __name__ == "__main__":
    main()
