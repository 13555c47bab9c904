"""Registry of drone backends, selected by ``env.backend``."""

from __future__ import annotations

from collections.abc import Callable

from herdctl.config.schema import BACKENDS, EnvConfig
from herdctl.errors import ConfigError
from herdctl.world.drones import DroneBackend, KinematicDrones

BackendFactory = Callable[[EnvConfig, int, int], DroneBackend]


def _kinematic(env: EnvConfig, n_worlds: int, n_slots: int) -> DroneBackend:
    return KinematicDrones(env.drone, n_worlds, n_slots, env.dt)


def _pybullet(env: EnvConfig, n_worlds: int, n_slots: int) -> DroneBackend:
    # Imported here: pybullet prints its build banner on import, which kinematic runs need not see.
    from herdctl.world.pybullet import PybulletDrones

    return PybulletDrones.from_env(env, n_worlds, n_slots)


_REGISTRY: dict[str, BackendFactory] = {"kinematic": _kinematic, "pybullet": _pybullet}
assert set(_REGISTRY) == set(BACKENDS), "config.BACKENDS and the backend registry disagree"


def make_backend(env: EnvConfig, n_worlds: int, n_slots: int) -> DroneBackend:
    """The drone backend named by ``env.backend`` for ``n_worlds`` worlds of ``n_slots`` drone slots."""
    try:
        factory = _REGISTRY[env.backend]
    except KeyError:
        raise ConfigError(f"env.backend={env.backend!r} is unknown: allowed {', '.join(BACKENDS)}") from None
    return factory(env, n_worlds, n_slots)
