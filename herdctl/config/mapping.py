"""Typed configs from mappings and back: :func:`from_mapping` turns a (Hydra-composed) mapping into a frozen
dataclass and rejects unknown keys and wrong types, naming the key; :func:`require` is the range check each
schema's ``validate`` raises with. The core of herdctl takes these dataclasses, so it can be used from plain
Python without Hydra."""

from __future__ import annotations

import dataclasses
import math
import types
import typing
from collections.abc import Mapping
from typing import Any, TypeVar

from omegaconf import DictConfig, OmegaConf

from herdctl.errors import ConfigError

T = TypeVar("T")


def require(ok: bool, key: str, value: Any, allowed: str) -> None:
    """Raise a :class:`ConfigError` naming ``key``, its ``value`` and what is ``allowed`` unless ``ok``."""
    if not ok:
        raise ConfigError(f"{key}={value!r} is out of range: allowed {allowed}")


def require_positive(config: Any, prefix: str, **units: str) -> None:
    """:func:`require` each named field of ``config`` to be ``> 0``, in order; ``units`` maps a field's name
    to its unit for the message (``""`` for none): ``require_positive(self, prefix, dt="s")`` raises
    ``<prefix>.dt=-1.0 is out of range: allowed > 0 s``."""
    for name, unit in units.items():
        value = getattr(config, name)
        require(value > 0, f"{prefix}.{name}", value, f"> 0 {unit}".rstrip())


def require_non_negative(config: Any, prefix: str, **units: str) -> None:
    """As :func:`require_positive`, for fields that must be ``>= 0``."""
    for name, unit in units.items():
        value = getattr(config, name)
        require(value >= 0, f"{prefix}.{name}", value, f">= 0 {unit}".rstrip())


def require_at_least(config: Any, prefix: str, minimum: int, *names: str) -> None:
    """:func:`require` each named integer field of ``config`` to be ``>= minimum``, in order (allowed: ``an
    integer >= <minimum>``)."""
    for name in names:
        value = getattr(config, name)
        require(value >= minimum, f"{prefix}.{name}", value, f"an integer >= {minimum}")


def _type_name(tp: Any) -> str:
    return getattr(tp, "__name__", str(tp))


def _kind(value: Any) -> str:
    """What a YAML value is, in the words a type error uses: ``a string``, ``a number``, ..."""
    if value is None:
        return "null"
    if isinstance(value, bool):
        return "a boolean"
    if isinstance(value, int):
        return "an integer"
    if isinstance(value, float):
        return "a decimal number"
    if isinstance(value, str):
        return "a string"
    if isinstance(value, Mapping):
        return "a mapping"
    if hasattr(value, "__iter__"):
        return "a list"
    return f"a {type(value).__name__}"


def type_error(key: str, value: Any, expected: str) -> ConfigError:
    """The :class:`ConfigError` for ``key=value`` of the wrong type: it says so, what type was expected and
    what type was given (a value of the right type outside its range is :func:`require`'s error instead)."""
    return ConfigError(f"{key}={value!r} has the wrong type: expected {expected}, got {_kind(value)}")


def coerce(value: Any, tp: Any, key: str) -> Any:
    """Check ``value`` against the annotation ``tp`` and convert lists to tuples and ints to floats."""
    origin = typing.get_origin(tp)
    if dataclasses.is_dataclass(tp):
        if not isinstance(value, Mapping):
            raise type_error(key, value, f"a mapping of {_type_name(tp)} keys")
        return from_mapping(tp, value, key)
    if origin in (typing.Union, types.UnionType):
        args = typing.get_args(tp)
        if value is None and type(None) in args:
            return None
        inner = [a for a in args if a is not type(None)]
        return coerce(value, inner[0], key)
    if origin is tuple:
        args = typing.get_args(tp)
        if isinstance(value, (str, bytes, Mapping)) or not hasattr(value, "__iter__"):
            raise type_error(key, value, "a list")
        items = list(value)
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(coerce(v, args[0], f"{key}[{i}]") for i, v in enumerate(items))
        if len(items) != len(args):
            raise ConfigError(f"{key}: expected a list of {len(args)} values, got {len(items)}: {items!r}")
        return tuple(coerce(v, a, f"{key}[{i}]") for i, (v, a) in enumerate(zip(items, args, strict=True)))
    if tp is bool:
        if not isinstance(value, bool):
            raise type_error(key, value, "true or false")
        return value
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise type_error(key, value, "an integer")
        return value
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise type_error(key, value, "a number")
        if not math.isfinite(float(value)):
            raise ConfigError(f"{key}={value!r} is out of range: allowed a finite number")
        return float(value)
    if tp is str:
        if not isinstance(value, str):
            raise type_error(key, value, "a string")
        return value
    if tp is Any:
        return value
    raise TypeError(f"unsupported annotation {tp!r} for {key}")


def from_mapping(cls: type[T], data: Mapping[str, Any], prefix: str = "") -> T:
    """Build the dataclass ``cls`` from ``data``, rejecting unknown keys and wrong types by name.

    Keys missing from ``data`` take the dataclass defaults. Range checks are left to ``validate``.
    """
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)}  # type: ignore[arg-type]
    unknown = sorted(set(data) - set(fields))
    if unknown:
        where = f"{prefix}." if prefix else ""
        raise ConfigError(f"unknown key {where}{unknown[0]}: allowed keys are {', '.join(sorted(fields))}")
    kwargs = {
        name: coerce(data[name], hints[name], f"{prefix}.{name}" if prefix else name)
        for name in fields
        if name in data
    }
    return cls(**kwargs)


def to_dict(obj: Any) -> dict[str, Any]:
    """A plain-YAML-friendly dict of a config dataclass (tuples become lists)."""

    def convert(v: Any) -> Any:
        if isinstance(v, tuple):
            return [convert(x) for x in v]
        if isinstance(v, dict):
            return {k: convert(x) for k, x in v.items()}
        return v

    return convert(dataclasses.asdict(obj))


def to_container(cfg: DictConfig | dict[str, Any]) -> dict[str, Any]:
    """A plain dict of a composed config, interpolations resolved."""
    if isinstance(cfg, DictConfig):
        return OmegaConf.to_container(cfg, resolve=True)  # type: ignore[return-value]
    return dict(cfg)
