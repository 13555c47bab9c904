"""Composing the ``conf/`` tree with Hydra and turning it into herdctl's typed configs.

The CLI's ``train`` goes through ``@hydra.main`` (run folders, multirun); every other command composes with
Hydra's compose API here. Either way the result is checked by the dataclass schemas of
:mod:`herdctl.config`, so that an unknown key, a wrong type or a value out of range is one clear error.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from omegaconf import DictConfig, OmegaConf

from herdctl.config import CONF_ENV_VAR as CONF_ENV_VAR  # where tests and tools look for it
from herdctl.config import (
    DronesConfig,
    EnvConfig,
    RootConfig,
    ShieldConfig,
    WorldConfig,
    conf_dir,
    from_mapping,
    preset_config,
)
from herdctl.config import use_conf_dir as use_conf_dir  # the CLI's --config-dir
from herdctl.errors import ConfigError


def compose(overrides: Sequence[str] = (), config_name: str = "config") -> DictConfig:
    """Compose ``conf/<config_name>.yaml`` with Hydra override strings such as ``env.cattle.count=32``."""
    from hydra import compose as hydra_compose
    from hydra import initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra
    from hydra.errors import HydraException
    from omegaconf.errors import OmegaConfBaseException

    GlobalHydra.instance().clear()
    try:
        with initialize_config_dir(config_dir=str(conf_dir()), version_base="1.3", job_name="herdctl"):
            cfg = hydra_compose(config_name=config_name, overrides=list(overrides))
    except (HydraException, OmegaConfBaseException) as exc:
        raise ConfigError(hydra_message(exc)) from exc
    root_config(cfg)
    return cfg


def root_config(cfg: DictConfig | dict[str, Any]) -> RootConfig:
    """The validated :class:`RootConfig` of a composed config: ``seed=abc`` is a type error, ``seed=-1``
    out of range, whichever command reads the config."""
    from omegaconf.errors import OmegaConfBaseException

    keys = [f.name for f in dataclasses.fields(RootConfig)]
    try:
        data = {key: cfg[key] for key in keys if key in cfg}
    except OmegaConfBaseException as exc:
        raise ConfigError(hydra_message(exc)) from exc
    root = from_mapping(RootConfig, data)
    root.validate()
    return root


def hydra_message(exc: BaseException) -> str:
    """Hydra's message on one line: its first line, the presets of a group it lists ("Available options
    in 'reward'"), its numbered hints, and the cause's detail that names the key."""
    text = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
    lines = str(exc).splitlines()
    for i, line in enumerate(lines):  # a missing preset: name the group's presets, as Hydra's later lines do
        if line.startswith("Available options in "):
            options = []
            for option in lines[i + 1 :]:
                if not option.startswith("\t"):
                    break
                options.append(option.strip())
            text = f"{text}: allowed {', '.join(options)}"
            break
    hints = [line.split(". ", 1)[1] for line in lines[1:] if line[:1].isdigit() and ". " in line]
    if hints:  # Hydra's numbered ways out (an ambiguous comma list): kept, on the one line
        text = f"{text}: {'; '.join(h[:1].lower() + h[1:] for h in hints)}"
    cause = exc.__cause__
    if cause is not None and str(cause).strip():
        detail = str(cause).strip().splitlines()[0]
        if detail not in text:
            text = f"{text} ({detail})"
    return text


def to_container(cfg: DictConfig | dict[str, Any]) -> dict[str, Any]:
    """A plain dict of a composed config, interpolations resolved."""
    if isinstance(cfg, DictConfig):
        return OmegaConf.to_container(cfg, resolve=True)  # type: ignore[return-value]
    return dict(cfg)


def world_config(cfg: DictConfig | dict[str, Any]) -> WorldConfig:
    """The validated :class:`WorldConfig` of a composed config (its ``env``, ``drones`` and ``shield``
    groups). A config saved before the ``shield`` group (herdctl 43b66e6 and older) reads as
    :func:`legacy_shield` says."""
    data = to_container(cfg)
    env = dict(data.get("env", {}))
    avoidance = env.pop("avoidance", None)
    shield = data.get("shield")
    if avoidance is not None and shield is not None:
        raise ConfigError(
            "env.avoidance was replaced by the shield group: allowed shield=off|drones|full (conf/shield/)"
        )
    world = WorldConfig(
        env=from_mapping(EnvConfig, env, "env"),
        drones=from_mapping(DronesConfig, data.get("drones", {}), "drones"),
        shield=legacy_shield(avoidance) if shield is None else from_mapping(ShieldConfig, shield, "shield"),
    )
    world.validate()
    return world


def legacy_shield(avoidance: Mapping[str, Any] | None) -> ShieldConfig:
    """The shield of a config saved before the ``shield`` group replaced ``env.avoidance``: ``shield=drones``
    (with its default keys) where ``env.avoidance.enabled`` was true, ``shield=off`` otherwise; the old
    filter's own keys have no successor and are dropped."""
    enabled = bool(avoidance.get("enabled", False)) if isinstance(avoidance, Mapping) else False
    return preset_config(ShieldConfig, "shield", "shield/drones" if enabled else "shield/off")


# Folders of conf/ that hold no config presets: herdctl benchmark's definitions (herdctl.benchmark.config).
NOT_GROUPS: tuple[str, ...] = ("benchmark",)
# Hydra's own groups a herdctl user picks presets of (conf/config.yaml's defaults; conf/hydra/launcher/).
HYDRA_GROUPS: tuple[str, ...] = ("hydra/launcher",)


@dataclass(frozen=True)
class ConfigGroup:
    """A config group of ``conf/`` and its presets, as Hydra finds them.

    :param name: the group as overrides name it, e.g. ``reward`` or ``env/cattle``.
    :param presets: its presets (the ``.yaml`` names in its folder, and those of installed plugins), sorted.
    :param default: the preset the root config picks; ``None`` where the root config picks none (an optional
        group, added with ``+name=preset``).
    """

    name: str
    presets: tuple[str, ...]
    default: str | None

    @property
    def override(self) -> str:
        """How an override picks a preset: ``reward=`` for a group the root picks, ``+experiment=`` else."""
        return f"{self.name}=" if self.default is not None else f"+{self.name}="


def config_groups(config_name: str = "config") -> list[ConfigGroup]:
    """The config groups of ``conf/`` with their presets and defaults, read through Hydra (so what it lists
    is what an override accepts), ordered by name, Hydra's own groups last."""
    from hydra import compose as hydra_compose
    from hydra import initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra
    from hydra.core.object_type import ObjectType
    from hydra.errors import HydraException
    from omegaconf.errors import OmegaConfBaseException

    GlobalHydra.instance().clear()
    try:
        with initialize_config_dir(config_dir=str(conf_dir()), version_base="1.3", job_name="herdctl"):
            loader = GlobalHydra.instance().config_loader()
            names: list[str] = []
            pending = [g for g in loader.list_groups("") if g not in NOT_GROUPS and g != "hydra"]
            while pending:
                name = pending.pop(0)
                names.append(name)
                pending += [f"{name}/{sub}" for sub in loader.list_groups(name)]
            names = sorted(names) + list(HYDRA_GROUPS)
            choices = hydra_compose(config_name=config_name, return_hydra_config=True).hydra.runtime.choices
            groups = []
            for name in names:
                presets = tuple(sorted(loader.get_group_options(name, results_filter=ObjectType.CONFIG)))
                if presets:
                    groups.append(ConfigGroup(name, presets, choices.get(name)))
    except (HydraException, OmegaConfBaseException) as exc:
        raise ConfigError(hydra_message(exc)) from exc
    finally:
        GlobalHydra.instance().clear()
    return groups


def override_completions(incomplete: str, groups: Sequence[ConfigGroup] | None = None) -> list[str]:
    """Shell completions of a partly typed override: the groups (``rew`` -> ``reward=``), then a group's
    presets (``reward=r`` -> ``reward=ring``; ``+experiment=`` -> its presets)."""
    groups = config_groups() if groups is None else groups
    if "=" not in incomplete:
        return [g.override for g in groups if g.override.startswith(incomplete)]
    key, _, value = incomplete.partition("=")
    name = key.lstrip("+~")
    return [f"{key}={p}" for g in groups if g.name == name for p in g.presets if p.startswith(value)]
