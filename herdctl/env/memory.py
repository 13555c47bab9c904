"""The memory a batch of herding worlds takes, estimated from its config before any array is made.

Counted: the world's state (cattle, drones, action buffers), the step's biggest temporaries (the cattle's
neighbour pairs and the drones' push on every cow, the drone-to-cow distances the observation sorts), the
observations (paper eq. 8, float32, and the float64 temporaries they are written from) and, for a
trainer, the slot observations ``[observation | global state]`` with the copies the VecEnv hands out. Small
arrays (per-world scalars, rewards) are left out; the estimate is meant to catch a config that cannot fit
(100,000 cows), not to budget the last megabyte.
"""

from __future__ import annotations

from herdctl.env.config import HerdingEnvConfig
from herdctl.env.layout import observation_layout, state_layout
from herdctl.memory import PROCESS_BASE, MemoryEstimate, array_bytes

# Neighbours a cow has within its interaction range in a settled herd (an alpha lattice has 6; margin).
_NEIGHBOURS_PER_COW = 8
# float64 temporaries of the cattle step per pair or cow-drone entry (differences, distances, weights, ...).
_STEP_TEMPORARIES = 6


def slot_size(config: HerdingEnvConfig) -> int:
    """Values per drone slot of training's VecEnv: the observation, then the global state."""
    return observation_layout(config.obs, config.world).size + state_layout(config.world, config.obs).size


def world_memory(config: HerdingEnvConfig, n_worlds: int, vec_env: bool = False) -> MemoryEstimate:
    """Estimated bytes of ``n_worlds`` worlds of ``config`` while they step.

    :param config: the environment config.
    :param n_worlds: worlds stepped together, ``W``.
    :param vec_env: stepped through training's :class:`herdctl.env.HerdingVecEnv`, whose slot observations
        carry the global state (evaluation steps the core alone).
    """
    world = config.world
    cows, slots = world.env.cattle.count, world.drones.max
    obs = observation_layout(config.obs, world).size
    state = state_layout(world, config.obs).size
    buffered = config.obs.action_buffer_steps(world)
    pairs = cows * (cows - 1) / 2 if cows <= world.env.cattle.dense_max_cows else cows * _NEIGHBOURS_PER_COW
    parts = [
        ("interpreter and libraries", PROCESS_BASE),
        ("world state", array_bytes(n_worlds, 4 * cows + 10 * slots + 2 * buffered * slots)),
        ("cattle step", array_bytes(n_worlds, _STEP_TEMPORARIES * (pairs + cows * slots))),
        ("drone-cow distances", array_bytes(n_worlds, slots, 4 * cows)),
        (
            "observations",
            array_bytes(n_worlds, slots, obs, itemsize=4) + array_bytes(n_worlds, slots, 2 * obs),
        ),
        ("global state", array_bytes(n_worlds, state, itemsize=4)),
    ]
    if vec_env:
        # The shared array every shard writes, the copy step() returns, and the one the trainer keeps.
        parts.append(("slot observations", 3 * array_bytes(n_worlds, slots, obs + state, itemsize=4)))
    return MemoryEstimate(tuple(parts))
