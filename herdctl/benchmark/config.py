"""A benchmark's definition (``conf/benchmark/<name>.yaml``): what to train, what to evaluate, on what.

A benchmark trains every learned *setup* for every *seed* at one agent-step budget, then evaluates every
controller (each trained policy and each *baseline*) under every *condition*: the product of the condition
axes (for example the herd preset and the shield), each axis a mapping from a level's name to its Hydra
overrides. Every evaluation plays the same scenarios (``eval_overrides``, e.g. the test split), so the
results pair up episode by episode. The definition holds override strings only, so a benchmark can range
over any key of ``conf/`` without code of its own.
"""

from __future__ import annotations

import itertools
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from herdctl.config.mapping import from_mapping, require
from herdctl.errors import ConfigError

# Names of setups, baselines and condition levels become folder names and table labels.
_NAME_CHARS = set("abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789_-.")


def _check_name(kind: str, name: str) -> None:
    if not name or not set(name) <= _NAME_CHARS or name.startswith("."):
        raise ConfigError(f"{kind} name {name!r} is not allowed: use letters, digits, '_', '-' or '.'")


def _check_overrides(key: str, overrides: tuple[str, ...]) -> None:
    for override in overrides:
        if "=" not in override:
            raise ConfigError(f"{key}: {override!r} is not of the form key=value")
        if override.lstrip("+~").startswith(("hydra.", "hydra/", "seed=", "resume=", "init_from=")):
            raise ConfigError(
                f"{key}: {override!r} is set by the benchmark itself: seeds go in 'seeds', "
                "the launcher in 'launcher_overrides'"
            )


@dataclass(frozen=True)
class BenchmarkConfig:
    """One benchmark, as ``conf/benchmark/<name>.yaml`` writes it.

    :param name: the benchmark's name: ``results/<name>/`` and ``runs/benchmarks/<name>/``.
    :param description: one paragraph for the results' header.
    :param seeds: training seeds of every learned setup.
    :param agent_steps: the training budget of every setup, in agent-steps (one drone, one control step): each
        setup's curriculum budgets are scaled so that their sum is this (``curriculum.budget_scale``),
        so every setup gets the same budget. ``None`` keeps each curriculum's own budgets.
    :param setups: learned setups, name -> training overrides (``[]`` is the default config).
    :param train_overrides: overrides for every training job (after the setup's own).
    :param launcher_overrides: Hydra launcher settings for the training sweeps (joblib here; submitit_slurm or
        ray on a cluster: more seeds by changing these, not the code).
    :param baselines: rule-based controllers, name -> eval overrides (e.g. ``[controller=cbf]``).
    :param conditions: axis name -> level name -> overrides; every controller is evaluated under every
        combination of one level per axis.
    :param eval_overrides: overrides for every evaluation (the split, the protocol's size).
    :param eval_jobs: evaluations run at once (one process each).
    :param headline: axis -> level of the condition the README's headline table shows.
    :param compare_with: a baseline every learned setup is compared with scenario by scenario (where it is
        behind, by how much, on which scenarios); ``None``: no comparison.
    """

    name: str
    description: str = ""
    seeds: tuple[int, ...] = (0, 1, 2)
    agent_steps: int | None = None
    setups: Mapping[str, tuple[str, ...]] = field(default_factory=dict)
    train_overrides: tuple[str, ...] = ()
    launcher_overrides: tuple[str, ...] = ()
    baselines: Mapping[str, tuple[str, ...]] = field(default_factory=dict)
    conditions: Mapping[str, Mapping[str, tuple[str, ...]]] = field(default_factory=dict)
    eval_overrides: tuple[str, ...] = ()
    eval_jobs: int = 1
    headline: Mapping[str, str] = field(default_factory=dict)
    compare_with: str | None = None

    def validate(self) -> None:
        _check_name("benchmark", self.name)
        require(len(self.seeds) > 0, "seeds", list(self.seeds), "a non-empty list of seeds")
        require(all(s >= 0 for s in self.seeds), "seeds", list(self.seeds), "non-negative integers")
        require(len(set(self.seeds)) == len(self.seeds), "seeds", list(self.seeds), "distinct seeds")
        if self.agent_steps is not None:
            require(self.agent_steps >= 1, "agent_steps", self.agent_steps, "null or an integer >= 1")
        if not self.setups and not self.baselines:
            raise ConfigError("a benchmark needs at least one entry in setups or baselines")
        controllers = [*self.setups, *self.baselines]
        for name in controllers:
            _check_name("controller", name)
        if len(set(controllers)) != len(controllers):
            raise ConfigError(f"setups and baselines share a name: {sorted(controllers)}")
        for name, overrides in self.setups.items():
            _check_overrides(f"setups.{name}", overrides)
        for name, overrides in self.baselines.items():
            _check_overrides(f"baselines.{name}", overrides)
            if not any(o.startswith("controller=") for o in overrides):
                raise ConfigError(f"baselines.{name} needs a controller=<name> override")
        _check_overrides("train_overrides", self.train_overrides)
        _check_overrides("eval_overrides", self.eval_overrides)
        for axis, levels in self.conditions.items():
            _check_name("condition axis", axis)
            if not levels:
                raise ConfigError(f"conditions.{axis} has no levels")
            for level, overrides in levels.items():
                _check_name(f"conditions.{axis} level", level)
                _check_overrides(f"conditions.{axis}.{level}", overrides)
        for axis, level in self.headline.items():
            if axis not in self.conditions:
                raise ConfigError(
                    f"headline.{axis}: no such condition axis (allowed {sorted(self.conditions)})"
                )
            if level not in self.conditions[axis]:
                allowed = ", ".join(self.conditions[axis])
                raise ConfigError(f"headline.{axis}={level!r} is unknown: allowed {allowed}")
        require(self.eval_jobs >= 1, "eval_jobs", self.eval_jobs, "an integer >= 1")
        if self.compare_with is not None and self.compare_with not in self.baselines:
            allowed = ", ".join(self.baselines) or "none: the benchmark has no baselines"
            raise ConfigError(f"compare_with={self.compare_with!r} is not a baseline: allowed {allowed}")

    # -- derived -----------------------------------------------------------------------------------------
    @property
    def controllers(self) -> tuple[str, ...]:
        """Every controller of the tables, learned setups first."""
        return (*self.setups, *self.baselines)

    def condition_names(self) -> list[dict[str, str]]:
        """Every condition as ``{axis: level}``, in the order of the definition."""
        axes = list(self.conditions)
        levels = [list(self.conditions[a]) for a in axes]
        return [dict(zip(axes, combo, strict=True)) for combo in itertools.product(*levels)]

    def condition_overrides(self, condition: Mapping[str, str]) -> list[str]:
        return [o for axis, level in condition.items() for o in self.conditions[axis][level]]

    @property
    def headline_condition(self) -> dict[str, str]:
        """The condition of the README's headline table: ``headline``, else each axis' first level."""
        return {axis: self.headline.get(axis, next(iter(levels))) for axis, levels in self.conditions.items()}


def condition_key(condition: Mapping[str, str]) -> str:
    """A folder name for a condition, e.g. ``herd-moving_shield-full`` (``default`` with no axes)."""
    return "_".join(f"{axis}-{level}" for axis, level in condition.items()) or "default"


def _tuples(value: Any, key: str) -> tuple[str, ...]:
    if value is None:
        return ()
    if isinstance(value, str) or not isinstance(value, (list, tuple)):
        raise ConfigError(f"{key}: expected a list of override strings, got {value!r}")
    if not all(isinstance(v, str) for v in value):
        raise ConfigError(f"{key}: expected a list of override strings, got {value!r}")
    return tuple(value)


def _named(value: Any, key: str) -> dict[str, tuple[str, ...]]:
    if value is None:
        return {}
    if not isinstance(value, Mapping):
        raise ConfigError(f"{key}: expected a mapping of name -> list of overrides, got {value!r}")
    return {str(name): _tuples(overrides, f"{key}.{name}") for name, overrides in value.items()}


def benchmark_config(data: Mapping[str, Any], name: str) -> BenchmarkConfig:
    """The validated benchmark of a mapping (a parsed ``conf/benchmark/<name>.yaml``)."""
    if not isinstance(data, Mapping):
        raise ConfigError(f"benchmark {name!r}: expected a mapping, got {type(data).__name__}")
    plain = {k: v for k, v in data.items() if k not in ("setups", "baselines", "conditions", "headline")}
    plain.setdefault("name", name)
    for key in ("train_overrides", "launcher_overrides", "eval_overrides"):
        plain[key] = list(_tuples(plain.get(key), key))
    config = from_mapping(BenchmarkConfig, plain, "")
    conditions_raw = data.get("conditions") or {}
    if not isinstance(conditions_raw, Mapping):
        raise ConfigError(f"conditions: expected a mapping of axis -> levels, got {conditions_raw!r}")
    headline = data.get("headline") or {}
    if not isinstance(headline, Mapping):
        raise ConfigError(f"headline: expected a mapping of axis -> level, got {headline!r}")
    config = BenchmarkConfig(
        **{
            **{f: getattr(config, f) for f in config.__dataclass_fields__},
            "setups": _named(data.get("setups"), "setups"),
            "baselines": _named(data.get("baselines"), "baselines"),
            "conditions": {str(a): _named(v, f"conditions.{a}") for a, v in conditions_raw.items()},
            "headline": {str(k): str(v) for k, v in headline.items()},
        }
    )
    if config.name != name:
        raise ConfigError(f"benchmark file {name}.yaml says name={config.name!r}: they must agree")
    config.validate()
    return config


def benchmark_dir(conf: Path) -> Path:
    return conf / "benchmark"


def available(conf: Path) -> list[str]:
    """Names of the benchmarks defined under ``conf/benchmark/``."""
    return sorted(p.stem for p in benchmark_dir(conf).glob("*.yaml"))


def load_benchmark(name: str, conf: Path | None = None) -> BenchmarkConfig:
    """Read and validate ``conf/benchmark/<name>.yaml``; an unknown name lists the known ones."""
    from herdctl.config.location import conf_dir

    conf = conf_dir() if conf is None else conf
    path = benchmark_dir(conf) / f"{name}.yaml"
    if not path.is_file():
        known = ", ".join(available(conf)) or "none"
        raise ConfigError(f"benchmark {name!r} is unknown: allowed {known} (conf/benchmark/*.yaml)")
    try:
        data = yaml.safe_load(path.read_text(encoding="utf-8"))
    except yaml.YAMLError as exc:
        raise ConfigError(f"{path} is not valid YAML: {str(exc).splitlines()[0]}") from exc
    return benchmark_config(data or {}, name)
