"""Herding scenes as Foxglove messages, built with foxglove-sdk's maintained schemas.

A step of an episode is one ``foxglove.SceneUpdate`` (foxglove-sdk's :class:`foxglove.messages.SceneUpdate`,
protobuf-encoded; https://docs.foxglove.dev/docs/sdk/schemas/scene-update) with two entities that replace
themselves step after step: ``drones`` (one cube per active drone, in drone-slot order) and ``cows`` (one
sphere per cow, in herd order), in the ``world`` frame, at the drones' altitude and a cow's half height.
Played in Foxglove's 3D panel the topic animates the episode. Drones take their controller's colour and cows
the cattle's (:mod:`herdctl.tracking.palette`), as in the report's figures.

Reading back: :func:`scene_positions` takes a decoded message (the protobuf object that
``mcap_protobuf``'s decoder returns, or the JSON dict of logs written before herdctl used foxglove-sdk).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np
from foxglove import Schema
from foxglove.messages import (
    Color,
    CubePrimitive,
    KeyValuePair,
    Pose,
    Quaternion,
    SceneEntity,
    SceneUpdate,
    SpherePrimitive,
    Timestamp,
    Vector3,
)

from herdctl.tracking.errors import McapLogError
from herdctl.tracking.palette import COW_COLOUR, controller_colour, rgba

SCENE_UPDATE = "foxglove.SceneUpdate"
DRONES_ENTITY = "drones"
COWS_ENTITY = "cows"

RGBA = tuple[float, float, float, float]
XYZ = tuple[float, float, float]


def scene_schema() -> Schema:
    """foxglove-sdk's ``foxglove.SceneUpdate`` schema (protobuf ``FileDescriptorSet``)."""
    return SceneUpdate.get_schema()


@dataclass(frozen=True)
class SceneStyle:
    """How drones and cows look in Foxglove.

    :param drone_size: cube size (x, y, z) in metres.
    :param drone_color: RGBA in [0, 1]; :meth:`for_controller` takes the controller's palette colour.
    :param drone_z: drone altitude in metres (the world is planar; this is only for the 3D view).
    :param cow_size: sphere diameters (x, y, z) in metres.
    :param cow_color: RGBA in [0, 1].
    :param cow_z: height of a cow's centre in metres.
    :param frame_id: the frame all entities are in.
    """

    drone_size: XYZ = (0.35, 0.35, 0.12)
    drone_color: RGBA = rgba(controller_colour("rl"))
    drone_z: float = 0.45
    cow_size: XYZ = (0.7, 0.45, 0.5)
    cow_color: RGBA = rgba(COW_COLOUR)
    cow_z: float = 0.25
    frame_id: str = "world"

    @classmethod
    def for_controller(cls, controller: str) -> SceneStyle:
        """The default style with ``controller``'s drone colour (:func:`palette.controller_colour`)."""
        return cls(drone_color=rgba(controller_colour(controller)))


def _planar(xy: np.ndarray, name: str) -> np.ndarray:
    arr = np.asarray(xy, dtype=float)
    if arr.ndim != 2 or arr.shape[1] not in (2, 3):
        raise ValueError(f"{name} positions must have shape (n, 2) or (n, 3), got {arr.shape}")
    return arr


def _with_z(xy: np.ndarray, z: float) -> np.ndarray:
    return xy if xy.shape[1] == 3 else np.column_stack([xy, np.full(len(xy), float(z))])


def scene_update(
    time_ns: int,
    drones: np.ndarray,
    cows: np.ndarray,
    drone_mask: np.ndarray | None = None,
    style: SceneStyle = SceneStyle(),
    metadata: Mapping[str, Any] | None = None,
) -> SceneUpdate:
    """One step of an episode as a ``foxglove.SceneUpdate``.

    :param time_ns: the step's time in nanoseconds (entity timestamps; use the message's log time).
    :param drones: drone positions, ``(D, 2)`` in metres (or ``(D, 3)`` to give altitudes).
    :param cows: cow positions, ``(C, 2)`` in metres (or ``(C, 3)``).
    :param drone_mask: ``(D,)`` bool, the drone slots that fly; padded slots are left out.
    :param style: sizes, colours, altitudes.
    :param metadata: key-value pairs attached to both entities (values written as strings).
    :raises ValueError: positions of another shape, or a mask that does not match the drones.
    """
    d = _planar(drones, "drone")
    c = _planar(cows, "cow")
    if drone_mask is not None:
        mask = np.asarray(drone_mask, dtype=bool)
        if mask.shape != (d.shape[0],):
            raise ValueError(f"drone_mask must have shape ({d.shape[0]},), got {mask.shape}")
        d = d[mask]
    sec, nsec = divmod(int(time_ns), 1_000_000_000)
    stamp = Timestamp(sec=sec, nsec=nsec)
    meta = [KeyValuePair(key=str(k), value=str(v)) for k, v in (metadata or {}).items()]
    identity = Quaternion(x=0.0, y=0.0, z=0.0, w=1.0)

    def entity(entity_id: str, xyz: np.ndarray, size: XYZ, color: RGBA, sphere: bool) -> SceneEntity:
        size_v = Vector3(x=size[0], y=size[1], z=size[2])
        color_v = Color(r=color[0], g=color[1], b=color[2], a=color[3])
        kind = SpherePrimitive if sphere else CubePrimitive
        prims = [
            kind(pose=Pose(position=Vector3(x=x, y=y, z=z), orientation=identity), size=size_v, color=color_v)
            for x, y, z in xyz.tolist()
        ]
        return SceneEntity(
            timestamp=stamp,
            frame_id=style.frame_id,
            id=entity_id,
            metadata=meta,
            **({"spheres": prims} if sphere else {"cubes": prims}),
        )

    return SceneUpdate(
        entities=[
            entity(DRONES_ENTITY, _with_z(d, style.drone_z), style.drone_size, style.drone_color, False),
            entity(COWS_ENTITY, _with_z(c, style.cow_z), style.cow_size, style.cow_color, True),
        ]
    )


class ScenePositions(NamedTuple):
    """Positions recovered from a scene message.

    :param drones: ``(D, 2)`` planar positions of the drones that flew, in slot order.
    :param cows: ``(C, 2)`` planar positions of the cows, in herd order.
    """

    drones: np.ndarray
    cows: np.ndarray


def _field(node: Any, name: str) -> Any:
    return node.get(name, []) if isinstance(node, Mapping) else getattr(node, name)


def scene_positions(message: Any) -> ScenePositions:
    """The drone and cow positions of a decoded scene message (for reports and renders).

    :param message: a ``foxglove.SceneUpdate`` as ``mcap_protobuf`` decodes it, or as a JSON dict (logs
        written before herdctl used foxglove-sdk).
    :raises McapLogError: the message has no ``drones`` or no ``cows`` entity.
    """
    found: dict[str, np.ndarray] = {}
    for entity in _field(message, "entities"):
        entity_id = _field(entity, "id")
        kind = {DRONES_ENTITY: "cubes", COWS_ENTITY: "spheres"}.get(entity_id)
        if kind is None:
            continue
        prims = _field(entity, kind)
        points = [_field(_field(p, "pose"), "position") for p in prims]
        found[entity_id] = np.array([(_field(q, "x"), _field(q, "y")) for q in points], dtype=float).reshape(
            len(points), 2
        )
    missing = [e for e in (DRONES_ENTITY, COWS_ENTITY) if e not in found]
    if missing:
        raise McapLogError(f"not a herdctl scene message: no {' or '.join(missing)} entity")
    return ScenePositions(found[DRONES_ENTITY], found[COWS_ENTITY])
