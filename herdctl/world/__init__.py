"""The simulated world: cattle flocking, drone backends and scenarios, batched over worlds."""

from herdctl.world.drones import OWN_STATE_FIELDS, DroneBackend, KinematicDrones
from herdctl.world.scenario import Scenario, sample_scenarios
from herdctl.world.world import HerdingWorld

__all__ = [
    "OWN_STATE_FIELDS",
    "DroneBackend",
    "HerdingWorld",
    "KinematicDrones",
    "Scenario",
    "sample_scenarios",
]
