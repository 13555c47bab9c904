"""The cascaded PID that flies herdctl's pybullet Crazyflies from velocity commands (docs/facts.md
section 3)."""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from herdctl.config.schema import PybulletConfig
from herdctl.world.drones import GRAVITY
from herdctl.world.pybullet.model import QuadrotorModel


class AttitudeTarget(NamedTuple):
    """What the attitude loop tracks over one control period, for ``N`` drones.

    :param thrust_vector: world-frame force ``(N, 3)`` the rotors should produce, N.
    :param desired: desired body-to-world rotation ``(N, 3, 3)``: body z along the thrust vector, yaw 0.
    :param error_and_collective: ``(N, 4, 9)`` linear map from a flattened current rotation ``R`` to the
        attitude error ``vee(R_d^T R - R^T R_d)`` (3 rows) and the thrust projected on the current body
        z (1 row), both linear in ``R`` while ``R_d`` and the thrust vector are held.
    """

    thrust_vector: np.ndarray
    desired: np.ndarray
    error_and_collective: np.ndarray


class CascadedPID:
    """The cascaded PID of docs/facts.md section 3 for ``n`` drone slots, every quantity an array over the
    slots.

    Velocity command -> thrust vector (:meth:`attitude_target`, once per control period) -> attitude ->
    motor PWM -> rpm (:meth:`rotor_rpm`, every attitude period). Integrator states are kept per slot
    ``(n, ...)``; the methods take the flat indices ``(N,)`` of the slots that fly and arrays ``(N, ...)``
    of their state, so one call serves every drone of every world.

    The PWM stage is computed in rpm: ``rpm = scale * clip(pwm_thrust + mixer @ torque, pwm_min, pwm_max)
    + offset`` equals ``clip(rpm_thrust + scale * mixer @ torque, rpm(pwm_min), rpm(pwm_max))``.

    :param config: gains and motor constants.
    :param model: the quadrotor's mass and rotor layout.
    :param n_slots: number of slots the integrators are kept for (worlds x drone slots).
    """

    def __init__(self, config: PybulletConfig, model: QuadrotorModel, n_slots: int) -> None:
        self.config = config
        self.model = model
        self.weight = model.mass * GRAVITY
        self.velocity_gain = np.array(config.velocity_gain)
        self.tan_max_tilt = math.tan(math.radians(config.max_tilt))
        self.negative_attitude_gain = -np.array(config.attitude_gain)
        self.negative_rate_gain = -np.array(config.attitude_rate_gain)
        self.attitude_integral_gain = np.array(config.attitude_integral_gain)
        self.attitude_integral_limit = np.array(config.attitude_integral_limit)
        scale, offset = config.pwm_to_rpm_scale, config.pwm_to_rpm_offset
        self.rpm_mixer_t = scale * model.mixer().T  # (3, 4): torque command (PWM) -> rotor rpm offsets
        self.rpm_min = scale * config.pwm_min + offset
        self.rpm_max = scale * config.pwm_max + offset
        self.rpm_per_sqrt_newton = 1.0 / math.sqrt(4.0 * config.thrust_coefficient)
        self.altitude_integral = np.zeros(n_slots)  # m s
        self.attitude_integral = np.zeros((n_slots, 3))  # rad s

    def reset(self, slots: np.ndarray) -> None:
        """Zero the integrators of the flat slot indices ``slots`` ``(k,)``."""
        self.altitude_integral[slots] = 0.0
        self.attitude_integral[slots] = 0.0

    def attitude_target(
        self,
        slots: np.ndarray,
        altitude: np.ndarray,
        velocity: np.ndarray,
        velocity_command: np.ndarray,
        altitude_target: float,
        dt: float,
    ) -> AttitudeTarget:
        """The outer loop: thrust vector and desired attitude for the next control period.

        Thrust vector, x and y: ``velocity_gain * (command - velocity)``; z: weight plus a PID on the
        altitude error (its rate term on the vertical velocity). The horizontal part is cut so the vector
        leans at most ``max_tilt`` from vertical: a large command change must neither tip the drone over
        nor spend the thrust that holds it up.

        :param slots: flat slot indices ``(N,)``.
        :param altitude: ``(N,)`` m. velocity: world-frame ``(N, 3)`` m/s. velocity_command: ``(N, 2)`` m/s.
        :param altitude_target: m. dt: control period, s.
        """
        cfg = self.config
        error_z = altitude_target - altitude
        integral = self.altitude_integral[slots] + error_z * dt
        integral = np.clip(integral, -cfg.altitude_integral_limit, cfg.altitude_integral_limit)
        self.altitude_integral[slots] = integral
        force = np.empty((slots.size, 3))
        force[:, :2] = self.velocity_gain[:2] * (velocity_command - velocity[:, :2])
        force_z = (
            self.weight
            + cfg.altitude_gain * error_z
            + cfg.altitude_integral_gain * integral
            - self.velocity_gain[2] * velocity[:, 2]
        )
        force[:, 2] = np.maximum(force_z, 1e-6)  # never ask to fly upside down
        horizontal = np.sqrt(force[:, 0] ** 2 + force[:, 1] ** 2)
        force[:, :2] *= np.minimum(1.0, force[:, 2] * self.tan_max_tilt / np.maximum(horizontal, 1e-12))[
            :, None
        ]

        # Desired axes: z along the force, y = z x (1, 0, 0) normalised (yaw 0), x = y x z.
        z_d = force / np.sqrt((force * force).sum(-1))[:, None]
        y_d = np.stack([np.zeros(slots.size), z_d[:, 2], -z_d[:, 1]], axis=-1)
        y_d /= np.sqrt(z_d[:, 1] ** 2 + z_d[:, 2] ** 2)[:, None]
        x_d = np.stack(
            [y_d[:, 1] * z_d[:, 2] - y_d[:, 2] * z_d[:, 1], y_d[:, 2] * z_d[:, 0], -y_d[:, 1] * z_d[:, 0]],
            axis=-1,
        )
        desired = np.stack([x_d, y_d, z_d], axis=-1)  # columns are the desired body axes
        # With M = R_d^T R, M_ij = sum_c R_d[c, i] R[c, j]; R flattened row-major has R[c, j] at 3c + j.
        linear = np.zeros((slots.size, 4, 9))
        linear[:, 0, 1::3], linear[:, 0, 2::3] = desired[:, :, 2], -desired[:, :, 1]  # M21 - M12
        linear[:, 1, 2::3], linear[:, 1, 0::3] = desired[:, :, 0], -desired[:, :, 2]  # M02 - M20
        linear[:, 2, 0::3], linear[:, 2, 1::3] = desired[:, :, 1], -desired[:, :, 0]  # M10 - M01
        linear[:, 3, 2::3] = force  # force . (R e_z)
        return AttitudeTarget(force, desired, linear)

    def rotor_rpm(
        self,
        slots: np.ndarray,
        target: AttitudeTarget,
        rotation: np.ndarray,
        body_rates: np.ndarray,
        dt: float,
    ) -> np.ndarray:
        """The inner loop: rotor speeds ``(N, 4)`` in rpm that turn the body towards ``target``.

        Torque command (PWM) ``-P e - D omega + I integral(-e)`` with ``e = vee(R_d^T R - R^T R_d)``, each
        axis clipped to ``max_torque_pwm``; collective thrust from the thrust vector projected on the
        current body z; both mixed onto the rotors and clipped to the PWM range.

        :param slots: flat slot indices ``(N,)``.
        :param target: from :meth:`attitude_target`.
        :param rotation: current body-to-world rotation ``(N, 3, 3)``.
        :param body_rates: body-frame angular velocity ``(N, 3)``, rad/s.
        :param dt: period over which the result is held, s.
        """
        cfg = self.config
        error_and_collective = np.matmul(target.error_and_collective, rotation.reshape(-1, 9, 1))[:, :, 0]
        error = error_and_collective[:, :3]
        integral = self.attitude_integral[slots] - error * dt
        # np.minimum/np.maximum: np.clip's Python wrapper costs more than the maths on a few drones.
        integral = np.minimum(
            np.maximum(integral, -self.attitude_integral_limit), self.attitude_integral_limit
        )
        self.attitude_integral[slots] = integral
        torque = (
            self.negative_attitude_gain * error
            + self.negative_rate_gain * body_rates
            + self.attitude_integral_gain * integral
        )
        torque = np.minimum(np.maximum(torque, -cfg.max_torque_pwm), cfg.max_torque_pwm)
        rpm_thrust = np.sqrt(np.maximum(error_and_collective[:, 3], 0.0)) * self.rpm_per_sqrt_newton
        rpm = rpm_thrust[:, None] + torque @ self.rpm_mixer_t
        return np.minimum(np.maximum(rpm, self.rpm_min), self.rpm_max)
