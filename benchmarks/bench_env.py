"""Environment step speed (issue 4): the SB3 VecEnv step with observations and rewards.

64 worlds x 12 drone slots (768 VecEnv slots), the paper's 16 cows, kinematic backend, uniform random
actions in [-1, 1], auto-reset included (random drones collide often, so resets are part of the cost).
Every slot counts as an agent-step, padded ones too, since a trainer pays for them. Two modes: the actor
observation alone (the target), and ``global_state_in_obs=True`` (each slot's observation followed by its
world's global state, what herdctl's trainer uses). A second table: the default config's training
environment (the ring setup's world and rewards), 256 worlds, stepped in one process and in two shards
(``processes=2``, :mod:`herdctl.env.shards`), and the ratio.

Run: ``make bench`` or ``.venv/bin/python benchmarks/bench_env.py``. Target on the 2-core reference machine:
at least 300,000 agent-steps/s (actor observation mode), median over repeats.
"""

from __future__ import annotations

import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import median_rate, print_table  # noqa: E402

from herdctl.config.defaults import preset_config  # noqa: E402
from herdctl.config.hydra import compose  # noqa: E402
from herdctl.config.schema import DronesConfig, ShieldConfig, WorldConfig  # noqa: E402
from herdctl.env import HerdingEnvConfig, HerdingVecEnv, ObservationConfig, TaskConfig  # noqa: E402
from herdctl.env.config import env_config, paper_reward  # noqa: E402

TARGET = 300_000  # agent-steps/s


def make_env(n_worlds: int, n_drones: int, global_state_in_obs: bool) -> HerdingVecEnv:
    # The paper's env, as this row has always measured: eq. (8) observation, its reward terms, no shield
    # (the schemas' defaults are herdctl's own setup, with the shield and the ring's per-step enclosure).
    drones = DronesConfig(min=4, max=n_drones)
    world = WorldConfig(drones=drones, shield=preset_config(ShieldConfig, "shield", "shield/off"))
    obs = preset_config(ObservationConfig, "obs", "obs/default")
    config = HerdingEnvConfig(world=world, obs=obs, task=TaskConfig(reward=paper_reward(), drones=drones))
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
    results.update(sharded(steps=steps, repeats=repeats))
    return results


def sharded(n_worlds: int = 256, steps: int = 300, repeats: int = 5) -> dict[str, float]:
    """The default training environment in one process and in two shards (an even split: this process
    does nothing else here), their repeats interleaved so that a drifting machine drifts for both; prints
    a table, returns ``{"processes=N": median agent-steps/s}``."""
    config = env_config(compose([]))
    rng = np.random.default_rng(0)
    envs = {p: HerdingVecEnv(config, n_worlds, seed=0, global_state_in_obs=True, processes=p) for p in (1, 2)}
    try:
        actions = rng.uniform(-1.0, 1.0, size=(steps, envs[1].num_envs, 2)).astype(np.float32)
        times: dict[int, list[float]] = {p: [] for p in envs}
        for env in envs.values():
            env.reset()
            for a in actions[:20]:  # warm-up
                env.step(a)
        for _ in range(repeats):
            for p, env in envs.items():
                start = time.perf_counter()
                for a in actions:
                    env.step(a)
                times[p].append(time.perf_counter() - start)
    finally:
        for env in envs.values():
            env.close()
    rates = {f"processes={p}": steps * envs[p].num_envs / statistics.median(t) for p, t in times.items()}
    one = rates["processes=1"]
    print_table(
        f"bench_env: the default training env (ring setup), {n_worlds} worlds, "
        f"median of {repeats} x {steps} steps, interleaved",
        ("processes", "agent-steps/s", "ratio"),
        [(name.split("=")[1], f"{rate:,.0f}", f"{rate / one:.2f}x") for name, rate in rates.items()],
    )
    return rates


if __name__ == "__main__":
    main()
