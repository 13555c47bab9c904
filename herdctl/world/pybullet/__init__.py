"""Rigid-body Crazyflie drones in pybullet, ``env.backend=pybullet``: the quadrotor model (``model``), its
cascaded PID (``pid``), the batched backend (``backend``) and test flights (``flights``). Importing it imports
pybullet; ``herdctl.world.backends`` imports it only when the pybullet backend is asked for."""

from herdctl.world.pybullet.backend import COLLISION_DISTANCE, DroneCollisions, PybulletDrones
from herdctl.world.pybullet.flights import fly, turning_commands
from herdctl.world.pybullet.model import CF2X_URDF, QuadrotorModel, matrix_to_euler, quaternion_to_matrix
from herdctl.world.pybullet.pid import AttitudeTarget, CascadedPID

__all__ = [
    "CF2X_URDF",
    "COLLISION_DISTANCE",
    "AttitudeTarget",
    "CascadedPID",
    "DroneCollisions",
    "PybulletDrones",
    "QuadrotorModel",
    "fly",
    "matrix_to_euler",
    "quaternion_to_matrix",
    "turning_commands",
]
