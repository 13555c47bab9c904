"""Each schema's defaults, read once from the YAML: a schema marked :func:`conf_defaults` takes them from the
default config composed from herdctl's own ``conf/`` tree (the presets ``conf/config.yaml``'s defaults list
picks), so that each default is written once, where users read it, and ``Schema()`` in Python is the setup
``herdctl train`` runs with no overrides."""

from __future__ import annotations

import copy
import dataclasses
import functools
import typing
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any, TypeVar

from herdctl.config.location import herdctl_conf_dir
from herdctl.config.mapping import coerce, from_mapping
from herdctl.errors import ConfigError

T = TypeVar("T")

# Keys of a defaults list that pick a preset of Hydra's own groups (the launcher): no schema reads them.
_HYDRA_GROUP = "hydra"


def _read_yaml(path: Path) -> tuple[dict[str, Any], bool]:
    """A config file's mapping and whether its ``# @package _global_`` header puts it at the root."""
    import yaml

    if not path.is_file():
        raise ConfigError(f"{path} does not exist: a defaults list names it")
    text = path.read_text(encoding="utf-8")
    # libyaml's safe loader where PyYAML was built with it: the same mapping, about ten times faster
    data = yaml.load(text, Loader=getattr(yaml, "CSafeLoader", yaml.SafeLoader)) or {}
    if not isinstance(data, dict):
        raise ConfigError(f"{path} must be a mapping of keys to give a schema its defaults")
    header = next((line for line in text.splitlines() if line.strip()), "")
    return data, header.replace(" ", "") == "#@package_global_"


def _merge(into: dict[str, Any], data: Mapping[str, Any]) -> None:
    """Merge ``data`` into ``into`` as Hydra merges configs: mappings key by key, anything else replaced."""
    for key, value in data.items():
        if isinstance(value, Mapping) and isinstance(into.get(key), dict):
            _merge(into[key], value)
        else:
            into[key] = copy.deepcopy(value) if isinstance(value, (dict, list)) else value


def _merge_at(into: dict[str, Any], package: str, data: Mapping[str, Any]) -> None:
    for part in package.split(".") if package else ():
        into = into.setdefault(part, {})
    _merge(into, data)


def _entries(path: Path, defaults: Any) -> list[tuple[str | None, str]]:
    """A defaults list as ``(subgroup or None, name)`` pairs; ``(None, "_self_")`` marks the file's own keys
    (at the end where the list does not place them, as in Hydra 1.1 and later)."""
    entries: list[tuple[str | None, str]] = []
    for entry in defaults or []:
        if isinstance(entry, str):
            entries.append((None, entry))
        elif isinstance(entry, Mapping) and len(entry) == 1:
            ((group, name),) = entry.items()
            entries.append((str(group), str(name)))
        else:
            raise ConfigError(f"{path}: defaults entry {entry!r} is not one herdctl's schemas can follow")
    if (None, "_self_") not in entries:
        entries.append((None, "_self_"))
    return entries


def _group_preset(conf: Path, group: str, name: str) -> tuple[dict[str, Any], bool]:
    """``conf/<group>/<name>.yaml`` with its defaults list followed: a plain entry is a preset of the same
    group merged in its place, ``sub: name`` a preset of the subgroup ``<group>/sub`` under the key ``sub``
    (the two forms herdctl's presets use; any other is refused by name). Returns the mapping and whether
    it belongs at the root (``# @package _global_``)."""
    path = conf / group / f"{name}.yaml"
    data, at_root = _read_yaml(path)
    merged: dict[str, Any] = {}
    for sub, entry in _entries(path, data.pop("defaults", None)):
        if sub is None and entry == "_self_":
            _merge(merged, data)
        elif sub is None:
            _merge(merged, _group_preset(conf, group, entry)[0])
        elif sub.startswith(("override ", "/")) or "@" in sub:
            raise ConfigError(
                f"{path}: defaults entry {sub}: {entry} is not one herdctl's schemas can follow"
            )
        else:
            _merge_at(merged, sub.replace("/", "."), _group_preset(conf, f"{group}/{sub}", entry)[0])
    return merged, at_root


@functools.cache
def _composed_default(conf: Path, picks: tuple[tuple[str, str], ...]) -> dict[str, Any]:
    root, _ = _read_yaml(conf / "config.yaml")
    entries = _entries(conf / "config.yaml", root.pop("defaults", None))
    root.pop(_HYDRA_GROUP, None)  # Hydra's own settings, not part of a composed job config
    chosen = dict(picks)
    composed: dict[str, Any] = {}
    for group, name in entries:
        if group is None and name == "_self_":
            _merge(composed, root)
        elif group is None or group.startswith(("override ", _HYDRA_GROUP)):
            if group is None or not group.removeprefix("override ").startswith(_HYDRA_GROUP):
                raise ConfigError(f"conf/config.yaml: defaults entry {group or name!r} is not a group choice")
        else:
            values, at_root = _group_preset(conf, group, chosen.pop(group, name))
            _merge_at(composed, "" if at_root else group.replace("/", "."), values)
    if chosen:
        group = next(iter(chosen))
        raise ConfigError(f"{group} is not a group conf/config.yaml's defaults list picks a preset of")
    return composed


def default_values(key: str | None = None, preset: str | None = None) -> dict[str, Any]:
    """The mapping at the dotted ``key`` of herdctl's default config, as Hydra composes it from herdctl's own
    ``conf/`` tree with no overrides (``conf/config.yaml``'s defaults list picks each group's preset), read
    straight from the YAML: e.g. ``default_values("shield")`` is ``conf/shield/drones.yaml`` merged onto
    ``full.yaml``. Interpolations stay unresolved.

    :param key: e.g. ``"reward.drone_cattle"``; ``None``: the whole config.
    :param preset: ``"group/name"`` composes with that group's preset instead of the default one
        (``"controller/cbf"``: as ``controller=cbf``).
    """
    picks: tuple[tuple[str, str], ...] = ()
    if preset is not None:
        group, _, name = preset.rpartition("/")
        picks = ((group, name),)
    data: Any = _composed_default(herdctl_conf_dir(), picks)
    for part in key.split(".") if key else ():
        if not isinstance(data, Mapping) or part not in data:
            where = f" with {preset}" if preset else ""
            raise ConfigError(f"the default config{where} has no key {key}")
        data = data[part]
    return data


def preset_config(cls: type[T], key: str, preset: str) -> T:
    """The schema ``cls`` of the mapping at ``key`` in the default config composed with ``preset`` picked:
    e.g. ``preset_config(ShieldConfig, "shield", "shield/off")`` is ``shield=off``'s shield."""
    return from_mapping(cls, default_values(key, preset), key)


def conf_defaults(key: str | None = None, preset: str | None = None) -> Callable[[type[T]], type[T]]:
    """Class decorator, placed below ``@dataclass``: every field written without a default takes the value
    at ``key.<field>`` of the default config herdctl's own ``conf/`` tree composes (:func:`default_values`),
    checked and converted as :func:`from_mapping` does, when an instance is made without it. So the YAML,
    with its units and sources, is the one place a default is written, and ``Schema()`` in Python is the
    setup ``herdctl train`` runs with no overrides: the preset a group's defaults list picks, not one named
    here.

    :param key: the dotted path of the schema's mapping in the composed config, e.g. ``"reward.terminal"``;
        ``None``: the root.
    :param preset: for a schema of a preset the default config does not pick (``"controller/cbf"``), compose
        with that one instead.
    """

    def decorate(cls: type[T]) -> type[T]:
        for name in cls.__dict__.get("__annotations__", {}):
            if name not in cls.__dict__:
                factory = functools.partial(_preset_default, cls, key, preset, name)
                setattr(cls, name, dataclasses.field(default_factory=factory))
        return cls

    return decorate


def _preset_default(cls: type, key: str | None, preset: str | None, name: str) -> Any:
    data = default_values(key, preset)
    where = f"{key}.{name}" if key else name
    if name not in data:
        with_preset = f" with {preset}" if preset else ""
        raise ConfigError(
            f"the default config{with_preset} has no key {where}: {cls.__name__} takes its defaults from it"
        )
    return coerce(data[name], typing.get_type_hints(cls)[name], where)
