"""Foxglove message types for herding scenes, as JSON: the schemas and the messages herdctl writes.

A step of an episode is one ``foxglove.SceneUpdate`` with two entities that replace themselves step after
step: ``drones`` (one cube per active drone, in drone-slot order) and ``cows`` (one sphere per cow, in herd
order), in the ``world`` frame, at the drones' altitude and a cow's half height. Played in Foxglove's 3D panel
the topic animates the episode.

The schemas are written here from Foxglove's documented message definitions (``foxglove.SceneUpdate``,
``SceneEntity``, ``SceneEntityDeletion``, ``CubePrimitive``, ``SpherePrimitive``, ``KeyValuePair``, ``Pose``,
``Vector3``, ``Quaternion``, ``Color``, ``time``, ``duration``). Of the entity's primitive lists only the two
herdctl fills, ``cubes`` and ``spheres``, are declared; Foxglove treats absent lists as empty.
"""

from __future__ import annotations

import functools
import json
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np

from herdctl.tracking._json import encode_json
from herdctl.tracking.errors import McapLogError

SCENE_UPDATE = "foxglove.SceneUpdate"
DRONES_ENTITY = "drones"
COWS_ENTITY = "cows"

_NUMBER = {"type": "number"}


def _object(title: str, description: str, properties: Mapping[str, Any]) -> dict[str, Any]:
    return {
        "title": title,
        "description": description,
        "type": "object",
        "properties": dict(properties),
        "required": list(properties),
    }


def _time(description: str, title: str = "time") -> dict[str, Any]:
    sec: dict[str, Any] = {"type": "integer"}
    if title == "time":
        sec["minimum"] = 0
    return {
        "type": "object",
        "title": title,
        "description": description,
        "properties": {"sec": sec, "nsec": {"type": "integer", "minimum": 0, "maximum": 999_999_999}},
    }


def _vector3(description: str) -> dict[str, Any]:
    return _object("foxglove.Vector3", description, {"x": _NUMBER, "y": _NUMBER, "z": _NUMBER})


def _pose(description: str) -> dict[str, Any]:
    return _object(
        "foxglove.Pose",
        description,
        {
            "position": _vector3("Point denoting position in 3D space"),
            "orientation": _object(
                "foxglove.Quaternion",
                "Quaternion denoting orientation in 3D space",
                {"x": _NUMBER, "y": _NUMBER, "z": _NUMBER, "w": _NUMBER},
            ),
        },
    )


def _color(description: str) -> dict[str, Any]:
    return _object("foxglove.Color", description, {"r": _NUMBER, "g": _NUMBER, "b": _NUMBER, "a": _NUMBER})


def _primitive(title: str, what: str, size: str) -> dict[str, Any]:
    return _object(
        title,
        f"A primitive representing a {what}",
        {
            "pose": _pose(f"Position of the center of the {what} and orientation of the {what}"),
            "size": _vector3(size),
            "color": _color(f"Color of the {what}"),
        },
    )


def scene_update_schema() -> dict[str, Any]:
    """The JSON schema of ``foxglove.SceneUpdate`` as herdctl writes it (see the module docstring)."""
    deletion = _object(
        "foxglove.SceneEntityDeletion",
        "Command to remove previously published entities",
        {
            "timestamp": _time(
                "Timestamp of the deletion. Only matching entities earlier than this are deleted."
            ),
            "type": {
                "title": "foxglove.SceneEntityDeletionType",
                "description": "Type of deletion action to perform",
                "oneOf": [
                    {
                        "title": "MATCHING_ID",
                        "const": 0,
                        "description": "Delete the entity with the given id",
                    },
                    {"title": "ALL", "const": 1, "description": "Delete all existing entities on the topic"},
                ],
            },
            "id": {
                "type": "string",
                "description": "Identifier which must match if `type` is `MATCHING_ID`.",
            },
        },
    )
    entity = {
        "title": "foxglove.SceneEntity",
        "description": "A visual element in a 3D scene. An entity may be composed of multiple primitives "
        "which all share the same frame of reference.",
        "type": "object",
        "properties": {
            "timestamp": _time("Timestamp of the entity"),
            "frame_id": {"type": "string", "description": "Frame of reference"},
            "id": {"type": "string", "description": "Identifier; replaces any prior entity with the same id"},
            "lifetime": _time("Time after `timestamp` at which the entity is removed; 0: never", "duration"),
            "frame_locked": {"type": "boolean", "description": "Whether the entity follows its frame"},
            "metadata": {
                "type": "array",
                "description": "Additional user-provided metadata associated with the entity",
                "items": _object(
                    "foxglove.KeyValuePair",
                    "A key with its associated value",
                    {"key": {"type": "string"}, "value": {"type": "string"}},
                ),
            },
            "cubes": {
                "type": "array",
                "description": "Cube primitives",
                "items": _primitive("foxglove.CubePrimitive", "cube", "Size of the cube along each axis"),
            },
            "spheres": {
                "type": "array",
                "description": "Sphere primitives",
                "items": _primitive("foxglove.SpherePrimitive", "sphere", "Size (diameter) of the sphere"),
            },
        },
        "required": ["timestamp", "frame_id", "id", "lifetime", "frame_locked", "metadata"],
    }
    return {
        "title": SCENE_UPDATE,
        "description": "An update to the entities displayed in a 3D scene",
        "type": "object",
        "properties": {
            "deletions": {"type": "array", "items": deletion, "description": "Scene entities to delete"},
            "entities": {"type": "array", "items": entity, "description": "Scene entities to add or replace"},
        },
        "required": ["deletions", "entities"],
    }


RGBA = tuple[float, float, float, float]
XYZ = tuple[float, float, float]


@dataclass(frozen=True)
class SceneStyle:
    """How drones and cows look in Foxglove, and how precisely positions are written.

    :param drone_size: cube size (x, y, z) in metres.
    :param drone_color: RGBA in [0, 1].
    :param drone_z: drone altitude in metres (the world is planar; this is only for the 3D view).
    :param cow_size: sphere diameters (x, y, z) in metres.
    :param cow_color: RGBA in [0, 1].
    :param cow_z: height of a cow's centre in metres.
    :param frame_id: the frame all entities are in.
    :param decimals: positions are rounded to this many decimals (4: 0.1 mm), which keeps messages short.
    """

    drone_size: XYZ = (0.35, 0.35, 0.12)
    drone_color: RGBA = (0.12, 0.47, 0.95, 1.0)
    drone_z: float = 0.45
    cow_size: XYZ = (0.7, 0.45, 0.5)
    cow_color: RGBA = (0.55, 0.33, 0.18, 1.0)
    cow_z: float = 0.25
    frame_id: str = "world"
    decimals: int = 4


_IDENTITY = {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}
_ZERO_DURATION = {"sec": 0, "nsec": 0}


def foxglove_time(time_ns: int) -> dict[str, int]:
    """A Foxglove ``time`` (``{"sec", "nsec"}``) from nanoseconds."""
    sec, nsec = divmod(int(time_ns), 1_000_000_000)
    return {"sec": sec, "nsec": nsec}


def _planar(xy: np.ndarray, name: str) -> np.ndarray:
    arr = np.asarray(xy, dtype=float)
    if arr.ndim != 2 or arr.shape[1] not in (2, 3):
        raise ValueError(f"{name} positions must have shape (n, 2) or (n, 3), got {arr.shape}")
    return arr


def _scene_arrays(
    drones: np.ndarray, cows: np.ndarray, drone_mask: np.ndarray | None
) -> tuple[np.ndarray, np.ndarray]:
    d = _planar(drones, "drone")
    c = _planar(cows, "cow")
    if drone_mask is not None:
        mask = np.asarray(drone_mask, dtype=bool)
        if mask.shape != (d.shape[0],):
            raise ValueError(f"drone_mask must have shape ({d.shape[0]},), got {mask.shape}")
        d = d[mask]
    return d, c


def _metadata(metadata: Mapping[str, Any] | None) -> list[dict[str, str]]:
    return [{"key": str(k), "value": str(v)} for k, v in (metadata or {}).items()]


def scene_update(
    time_ns: int,
    drones: np.ndarray,
    cows: np.ndarray,
    drone_mask: np.ndarray | None = None,
    style: SceneStyle = SceneStyle(),
    metadata: Mapping[str, Any] | None = None,
) -> dict[str, Any]:
    """One step of an episode as a ``foxglove.SceneUpdate`` message (a JSON-ready dict).

    :param time_ns: the step's time in nanoseconds (entity timestamps; use the message's log time).
    :param drones: drone positions, ``(D, 2)`` in metres (or ``(D, 3)`` to give altitudes).
    :param cows: cow positions, ``(C, 2)`` in metres (or ``(C, 3)``).
    :param drone_mask: ``(D,)`` bool, the drone slots that fly; padded slots are left out.
    :param style: sizes, colours, altitudes, precision.
    :param metadata: key-value pairs attached to both entities (values written as strings).
    """
    d, c = _scene_arrays(drones, cows, drone_mask)
    stamp = foxglove_time(time_ns)
    meta = _metadata(metadata)
    return {
        "deletions": [],
        "entities": [
            _entity(
                DRONES_ENTITY,
                "cubes",
                d,
                style.drone_z,
                style.drone_size,
                style.drone_color,
                stamp,
                meta,
                style,
            ),
            _entity(
                COWS_ENTITY, "spheres", c, style.cow_z, style.cow_size, style.cow_color, stamp, meta, style
            ),
        ],
    }


def scene_update_json(
    time_ns: int,
    drones: np.ndarray,
    cows: np.ndarray,
    drone_mask: np.ndarray | None = None,
    style: SceneStyle = SceneStyle(),
    metadata: Mapping[str, Any] | None = None,
) -> bytes:
    """:func:`scene_update` encoded as compact JSON, about five times faster than encoding the dict.

    The JSON text comes from a template cached per (entity, count, style) with only the times, metadata and
    positions filled in; it decodes to exactly :func:`scene_update`'s dict (a test checks this). Positions
    that are not finite fall back to encoding the dict (where they become ``null``).
    """
    d, c = _scene_arrays(drones, cows, drone_mask)
    d = np.round(d, style.decimals)
    c = np.round(c, style.decimals)
    if not (np.isfinite(d).all() and np.isfinite(c).all()):
        return encode_json(scene_update(time_ns, drones, cows, drone_mask, style, metadata))
    sec, nsec = divmod(int(time_ns), 1_000_000_000)
    meta = json.dumps(_metadata(metadata), separators=(",", ":"))
    drones_json = _entity_template(
        DRONES_ENTITY,
        "cubes",
        d.shape[0],
        d.shape[1],
        style.drone_z,
        style.drone_size,
        style.drone_color,
        style,
    ) % (sec, nsec, meta, *d.ravel().tolist())
    cows_json = _entity_template(
        COWS_ENTITY, "spheres", c.shape[0], c.shape[1], style.cow_z, style.cow_size, style.cow_color, style
    ) % (sec, nsec, meta, *c.ravel().tolist())
    return f'{{"deletions":[],"entities":[{drones_json},{cows_json}]}}'.encode()


def _compact(value: Any) -> str:
    return json.dumps(value, separators=(",", ":"))


@functools.lru_cache(maxsize=256)
def _entity_template(
    entity_id: str, kind: str, count: int, dims: int, z: float, size: XYZ, color: RGBA, style: SceneStyle
) -> str:
    """A %-format template of one entity: sec (%d), nsec (%d), metadata JSON (%s), then x, y[, z] (%r)."""
    z_field = "%r" if dims == 3 else repr(float(z)).replace("%", "%%")
    size_json = _compact({"x": size[0], "y": size[1], "z": size[2]})
    color_json = _compact({"r": color[0], "g": color[1], "b": color[2], "a": color[3]})
    primitive = (
        '{"pose":{"position":{"x":%r,"y":%r,"z":' + z_field + '},"orientation":' + _compact(_IDENTITY) + "},"
        '"size":' + size_json + ',"color":' + color_json + "}"
    )
    head = (
        '{"timestamp":{"sec":%d,"nsec":%d},"frame_id":'
        + _compact(style.frame_id).replace("%", "%%")
        + ',"id":'
        + _compact(entity_id)
        + ',"lifetime":'
        + _compact(_ZERO_DURATION)
        + ',"frame_locked":false,"metadata":%s,'
        + _compact(kind)
        + ":["
    )
    return head + ",".join([primitive] * count) + "]}"


def _entity(
    entity_id: str,
    kind: str,
    xy: np.ndarray,
    z: float,
    size: XYZ,
    color: RGBA,
    stamp: dict[str, int],
    meta: list[dict[str, str]],
    style: SceneStyle,
) -> dict[str, Any]:
    size_json = {"x": size[0], "y": size[1], "z": size[2]}
    color_json = {"r": color[0], "g": color[1], "b": color[2], "a": color[3]}
    rows = np.round(xy, style.decimals).tolist()
    if xy.shape[1] == 3:
        positions = [{"x": p[0], "y": p[1], "z": p[2]} for p in rows]
    else:
        positions = [{"x": p[0], "y": p[1], "z": z} for p in rows]
    return {
        "timestamp": stamp,
        "frame_id": style.frame_id,
        "id": entity_id,
        "lifetime": _ZERO_DURATION,
        "frame_locked": False,
        "metadata": meta,
        kind: [
            {"pose": {"position": p, "orientation": _IDENTITY}, "size": size_json, "color": color_json}
            for p in positions
        ],
    }


class ScenePositions(NamedTuple):
    """Positions recovered from a scene message.

    :param drones: ``(D, 2)`` planar positions of the drones that flew, in slot order.
    :param cows: ``(C, 2)`` planar positions of the cows, in herd order.
    """

    drones: np.ndarray
    cows: np.ndarray


def scene_positions(message: Mapping[str, Any]) -> ScenePositions:
    """The drone and cow positions of a decoded :func:`scene_update` message (for reports and renders)."""
    found: dict[str, np.ndarray] = {}
    for entity in message.get("entities", []):
        kind = {DRONES_ENTITY: "cubes", COWS_ENTITY: "spheres"}.get(entity.get("id"))
        if kind is None:
            continue
        prims = entity.get(kind, [])
        found[entity["id"]] = np.array(
            [(p["pose"]["position"]["x"], p["pose"]["position"]["y"]) for p in prims], dtype=float
        ).reshape(len(prims), 2)
    missing = [e for e in (DRONES_ENTITY, COWS_ENTITY) if e not in found]
    if missing:
        raise McapLogError(f"not a herdctl scene message: no {' or '.join(missing)} entity")
    return ScenePositions(found[DRONES_ENTITY], found[COWS_ENTITY])
