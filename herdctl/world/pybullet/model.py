"""The quadrotor's rigid-body constants (read from its URDF) and the rotation helpers the PID and the
backend share (docs/facts.md section 3)."""

from __future__ import annotations

import re
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np

from herdctl.errors import ConfigError

CF2X_URDF = Path(str(resources.files("herdctl.world") / "assets" / "cf2x.urdf"))
_ROTOR_NAME = re.compile(r"rotor_(\d+)_(ccw|cw)$")


@dataclass(frozen=True)
class QuadrotorModel:
    """Rigid-body constants of one quadrotor, read from its URDF.

    :param mass: kg.
    :param inertia: principal moments ``(3,)`` (Ixx, Iyy, Izz), kg m^2.
    :param rotor_xy: rotor positions in the body frame ``(4, 2)``, m.
    :param rotor_spin: ``(4,)``, +1 for a rotor turning counter-clockwise seen from above (its drag torque on
        the body points along -z), -1 for clockwise.
    :param collision_radius: radius of the collision cylinder, m.
    """

    mass: float
    inertia: np.ndarray
    rotor_xy: np.ndarray
    rotor_spin: np.ndarray
    collision_radius: float

    @classmethod
    def from_urdf(cls, path: Path = CF2X_URDF) -> QuadrotorModel:
        """Parse the one-link URDF: inertial mass and inertia, the ``rotor_<i>_<ccw|cw>`` visuals, the
        collision cylinder. Raises :class:`ConfigError` naming the file when one of them is missing."""
        links = ET.parse(path).getroot().findall("link")
        if len(links) != 1:
            raise ConfigError(f"{path}: expected one link (the rigid body), found {len(links)}")
        link = links[0]
        mass = link.find("inertial/mass")
        inertia = link.find("inertial/inertia")
        cylinder = link.find("collision/geometry/cylinder")
        if mass is None or inertia is None or cylinder is None:
            raise ConfigError(
                f"{path}: the link needs inertial/mass, inertial/inertia and a collision cylinder"
            )
        rotors: dict[int, tuple[float, float, float]] = {}
        for visual in link.findall("visual"):
            match = _ROTOR_NAME.match(visual.get("name", ""))
            if match is None:
                continue
            origin = visual.find("origin")
            x, y, _ = (
                float(v) for v in (origin.get("xyz", "0 0 0") if origin is not None else "0 0 0").split()
            )
            rotors[int(match.group(1))] = (x, y, 1.0 if match.group(2) == "ccw" else -1.0)
        if sorted(rotors) != [0, 1, 2, 3]:
            raise ConfigError(
                f"{path}: expected visuals rotor_0..rotor_3 (_ccw or _cw), found {sorted(rotors)}"
            )
        table = np.array([rotors[i] for i in range(4)])
        if table[:, 2].sum() != 0:
            raise ConfigError(f"{path}: two rotors must spin each way, spins are {table[:, 2].tolist()}")
        return cls(
            mass=float(mass.get("value")),
            inertia=np.array([float(inertia.get(k)) for k in ("ixx", "iyy", "izz")]),
            rotor_xy=table[:, :2],
            rotor_spin=table[:, 2],
            collision_radius=float(cylinder.get("radius")),
        )

    def wrench_matrix(self, thrust_coefficient: float, torque_coefficient: float) -> np.ndarray:
        """``(4, 4)`` map from squared rotor speeds (rpm^2) to the body wrench ``(thrust, tau_x, tau_y,
        tau_z)`` in N and N m: thrust ``kf rpm^2`` per rotor along body z, its moment about the centre of
        mass, and the drag torque ``km rpm^2`` against each rotor's spin."""
        x, y = self.rotor_xy[:, 0], self.rotor_xy[:, 1]
        kf, km = thrust_coefficient, torque_coefficient
        return np.stack([kf * np.ones(4), kf * y, -kf * x, -km * self.rotor_spin], axis=1)

    def mixer(self) -> np.ndarray:
        """``(4, 3)`` map from roll, pitch and yaw torque commands (PWM) to each rotor's PWM offset: +-half
        the roll command left and right, +-half the pitch command back and front, +-the yaw command on the
        rotors whose drag turns the body that way and against it (DSLPIDControl's gains assume this mixer)."""
        x, y = self.rotor_xy[:, 0], self.rotor_xy[:, 1]
        return np.stack([0.5 * np.sign(y), -0.5 * np.sign(x), -self.rotor_spin], axis=1)


def quaternion_to_matrix(quaternion: np.ndarray) -> np.ndarray:
    """Rotation matrices ``(N, 3, 3)`` (body to world) of unit quaternions ``(N, 4)`` in pybullet's
    ``(x, y, z, w)`` order."""
    q = quaternion
    outer = (q[:, :, None] * q[:, None, :]).reshape(-1, 16)
    return (outer @ _QUATERNION_OUTER_TO_MATRIX).reshape(-1, 3, 3)


def _rotation_quadratic_form() -> np.ndarray:
    """``(16, 9)`` map from the outer product ``q q^T`` (flattened) of a unit quaternion to its rotation
    matrix (flattened row-major). Each entry of R is a quadratic form in q (using x^2 + y^2 + z^2 + w^2 = 1
    for the diagonal), so one matrix product turns N quaternions into N matrices."""
    x, y, z, w = range(4)
    entries = (  # R_ij = sum of coefficient * q_a * q_b
        {(w, w): 1, (x, x): 1, (y, y): -1, (z, z): -1}, {(x, y): 2, (w, z): -2}, {(x, z): 2, (w, y): 2},
        {(x, y): 2, (w, z): 2}, {(w, w): 1, (x, x): -1, (y, y): 1, (z, z): -1}, {(y, z): 2, (w, x): -2},
        {(x, z): 2, (w, y): -2}, {(y, z): 2, (w, x): 2}, {(w, w): 1, (x, x): -1, (y, y): -1, (z, z): 1},
    )  # fmt: skip
    form = np.zeros((16, 9))
    for entry, terms in enumerate(entries):
        for (a, b), coefficient in terms.items():
            form[4 * a + b, entry] = coefficient
    return form


_QUATERNION_OUTER_TO_MATRIX = _rotation_quadratic_form()


def matrix_to_euler(rotation: np.ndarray) -> np.ndarray:
    """Z-Y-X Euler angles ``(N, 3)`` (roll, pitch, yaw) in rad of rotation matrices ``(N, 3, 3)``."""
    roll = np.arctan2(rotation[:, 2, 1], rotation[:, 2, 2])
    pitch = np.arcsin(np.clip(-rotation[:, 2, 0], -1.0, 1.0))
    yaw = np.arctan2(rotation[:, 1, 0], rotation[:, 0, 0])
    return np.stack([roll, pitch, yaw], axis=-1)
