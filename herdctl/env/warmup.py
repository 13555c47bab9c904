"""Compile herdctl's numba loops before a first run needs them (``herdctl env warmup``; ``make setup``).

The safety shield's step, the world's per-pair loops, the reward's and the observation's loops and the
enclosure's (polygon, winding number) are compiled by numba on first use and cached on disk
(:func:`herdctl.jit.compiled`). On a fresh clone that first use is a training's first rollout: it took about
17 s of compiling here, which delayed its first progress line and put the compile time into its first rate and
ETA. :func:`compile_loops` plays a few steps of small environments through every compiled loop training and
evaluation use, so that numba writes them to its cache; later processes load them in well under a second.
"""

from __future__ import annotations

import time

import numpy as np

from herdctl.config.hydra import compose
from herdctl.env.config import env_config
from herdctl.env.core import HerdingEnvCore

# The default setup (16 cows: every cow pair tested), a herd past env.cattle.dense_max_cows (the grid
# of cells) behind the full shield (cow barriers too), and the drive task (its paddock's loop, the
# observation's goal slice).
WARMUP_SETUPS: tuple[tuple[str, ...], ...] = (
    (),
    ("env.cattle.count=80", "drones.min=12", "drones.max=12", "shield=full"),
    ("task=drive", "reward=drive"),
)


def compile_loops(steps: int = 3, seed: int = 0) -> float:
    """Step two worlds of each of :data:`WARMUP_SETUPS` ``steps`` times under random actions.

    :param steps: control steps per setup (every loop runs on the first; more cover the shield's changed
        commands).
    :param seed: the actions' and the worlds' seed.
    :return: the wall seconds it took.
    """
    start = time.perf_counter()
    rng = np.random.default_rng(seed)
    for overrides in WARMUP_SETUPS:
        core = HerdingEnvCore(env_config(compose(list(overrides))), 2, seed=seed)
        try:
            core.reset(drone_counts=core.n_slots)
            for _ in range(steps):
                core.step(rng.uniform(-1.0, 1.0, size=(2, core.n_slots, 2)))
        finally:
            core.close()
    return time.perf_counter() - start
