"""Registry of drone backends, selected by ``env.backend``."""

from __future__ import annotations

from herdctl.config import BACKENDS, EnvConfig
from herdctl.errors import ConfigError
from herdctl.world.drones import DroneBackend, KinematicDrones

_REGISTRY: dict[str, type[DroneBackend]] = {"kinematic": KinematicDrones}
assert set(_REGISTRY) == set(BACKENDS), "config.BACKENDS and the backend registry disagree"


def make_backend(env: EnvConfig, n_worlds: int, n_slots: int) -> DroneBackend:
    """The drone backend named by ``env.backend`` for ``n_worlds`` worlds of ``n_slots`` drone slots."""
    try:
        cls = _REGISTRY[env.backend]
    except KeyError:
        raise ConfigError(f"env.backend={env.backend!r} is unknown: allowed {', '.join(BACKENDS)}") from None
    return cls(env.drone, n_worlds, n_slots, env.dt)
