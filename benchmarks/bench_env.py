"""Environment step speed (issue 4): the SB3 VecEnv step with observations and rewards.

64 worlds x 12 drone slots (768 VecEnv slots), the paper's 16 cows, kinematic backend, uniform random
actions in [-1, 1], auto-reset included (random drones collide often, so resets are part of the cost).
Every slot counts as an agent-step, padded ones too, since a trainer pays for them. Two modes: the actor
observation alone (the target), and ``global_state_in_obs=True`` (each slot's observation followed by its
world's global state, what herdctl's trainer uses).

Run: ``make bench`` or ``.venv/bin/python benchmarks/bench_env.py``. Target on the 2-core reference machine:
at least 300,000 agent-steps/s (actor observation mode), median over repeats.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import median_rate, print_table  # noqa: E402

from herdctl.config import DronesConfig, WorldConfig  # noqa: E402
from herdctl.env import HerdingEnvConfig, HerdingVecEnv, TaskConfig  # noqa: E402

TARGET = 300_000  # agent-steps/s


def make_env(n_worlds: int, n_drones: int, global_state_in_obs: bool) -> HerdingVecEnv:
    drones = DronesConfig(min=4, max=n_drones)
    config = HerdingEnvConfig(world=WorldConfig(drones=drones), task=TaskConfig(drones=drones))
    return HerdingVecEnv(config, n_worlds, seed=0, global_state_in_obs=global_state_in_obs)


def step_rate(env: HerdingVecEnv, steps: int, repeats: int) -> tuple[float, int]:
    """Median agent-steps per second, and the episodes ended during the measured steps."""
    env.reset()
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1.0, 1.0, size=(steps, env.num_envs, 2)).astype(np.float32)
    ended = 0

    def run() -> int:
        nonlocal ended
        for a in actions:
            _, _, dones, _ = env.step(a)
            ended += int(dones.sum()) // env.n_slots
        return steps * env.num_envs

    rate, _ = median_rate(run, repeats=repeats)
    return rate, ended


def main(n_worlds: int = 64, n_drones: int = 12, steps: int = 300, repeats: int = 5) -> dict[str, float]:
    """Measure both modes, print a table, return ``{mode: agent-steps/s}``."""
    rows, results = [], {}
    for mode, joined in (("actor obs", False), ("actor obs + global state", True)):
        env = make_env(n_worlds, n_drones, joined)
        rate, ended = step_rate(env, steps, repeats)
        env.close()
        results[mode] = rate
        slots = n_worlds * n_drones
        target = f">= {TARGET:,}: {'met' if rate >= TARGET else 'NOT met'}" if not joined else "-"
        episodes_per_step = ended / (steps * (repeats + 1))
        rows.append(
            (
                mode,
                f"{n_worlds} x {n_drones}",
                f"{rate:,.0f}",
                f"{1e6 * slots / rate:,.0f}",
                f"{episodes_per_step:.2f}",
                target,
            )
        )
    print_table(
        f"bench_env: SB3 VecEnv step, random actions, kinematic, median of {repeats} x {steps} steps",
        ("mode", "worlds x slots", "agent-steps/s", "us/step", "resets/step", "target"),
        rows,
    )
    return results


if __name__ == "__main__":
    main()
