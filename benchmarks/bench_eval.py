"""Evaluation protocol speed (issue 6): the full protocol for the CBF and a learned controller.

The paper's protocol is 5 drone counts x 100 episodes x 80 s at 60 Hz, for each controller; target: both
controllers in at most 10 minutes on the 2-core reference machine. By default this times one batch of 100
episodes at 8 drones per controller (median of ``--repeats``) and multiplies by the 5 drone counts;
``--full`` times the whole protocol once instead. The learned controller is a freshly initialised actor of
the default architecture whose drones hover, so that every episode runs its full length (worst case).

Run: ``make bench`` or ``.venv/bin/python benchmarks/bench_eval.py [--full] [--repeats N]``.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np
import torch as th

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import print_table  # noqa: E402

from herdctl.config.hydra import compose
from herdctl.config.mapping import to_container
from herdctl.control import CBFConfig, CBFController  # noqa: E402
from herdctl.control.learned import LearnedController  # noqa: E402
from herdctl.env import HerdingEnvCore  # noqa: E402
from herdctl.env.config import env_config  # noqa: E402
from herdctl.evaluate.config import EvalConfig  # noqa: E402
from herdctl.evaluate.plan import protocol_config  # noqa: E402
from herdctl.protocol.play import run_batch  # noqa: E402


def hovering_actor(obs_size: int) -> th.nn.Module:
    """The default actor's shape with a zero output layer: drones hover, no episode ends early, so the
    timing is the protocol's worst case (a trained policy's collisions only shorten it)."""
    th.manual_seed(0)
    out = th.nn.Linear(64, 2)
    th.nn.init.zeros_(out.weight)
    th.nn.init.zeros_(out.bias)
    return th.nn.Sequential(th.nn.Linear(obs_size, 64), th.nn.Tanh(), th.nn.Linear(64, 64), th.nn.Tanh(), out)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--full", action="store_true", help="time the whole protocol once")
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args(argv if argv is not None else [])
    th.set_num_threads(1)
    ev = EvalConfig()
    env = env_config(protocol_config(to_container(compose([])), ev))
    actor_cache: dict[int, th.nn.Module] = {}

    def learned(core: HerdingEnvCore) -> LearnedController:
        actor = actor_cache.setdefault(core.obs_size, hovering_actor(core.obs_size))
        return LearnedController(actor, core)

    factories = {"cbf": lambda core: CBFController(CBFConfig()), "rl": learned}
    rows = []
    total = 0.0
    for name, factory in factories.items():
        if args.full:
            start = time.perf_counter()
            for count in ev.drone_counts:
                run_batch(factory, env, count, np.arange(ev.episodes), ev.seed)
            seconds = time.perf_counter() - start
            how = "measured, whole protocol"
        else:
            times = []
            for _ in range(args.repeats):
                start = time.perf_counter()
                run_batch(factory, env, 8, np.arange(ev.episodes), ev.seed)
                times.append(time.perf_counter() - start)
            seconds = statistics.median(times) * len(ev.drone_counts)
            how = f"median of {args.repeats} batches at 8 drones x {len(ev.drone_counts)} counts"
        total += seconds
        rows.append((name, f"{seconds:.0f} s", how))
    rows.append(("both", f"{total:.0f} s", "target: <= 600 s"))
    print_table(
        "Evaluation protocol, 5 counts x 100 episodes x 80 s (issue 6)", ["controller", "time", "how"], rows
    )


if __name__ == "__main__":
    main(sys.argv[1:])
