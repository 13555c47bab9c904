"""Each default is written once, in conf/: the schemas take theirs from the default config it composes."""

from __future__ import annotations

import dataclasses
import functools
import shutil
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
import torch as th
from conftest import TINY_TRAIN
from stable_baselines3 import PPO

from herdctl.config import defaults, location, mapping
from herdctl.config.cattle import (
    CattleConfig,
    GrazingConfig,
    GroupObjectiveConfig,
    LaggardsConfig,
    PanicConfig,
)
from herdctl.config.hydra import compose
from herdctl.config.mapping import to_container
from herdctl.config.schema import (
    DroneConfig,
    DronesConfig,
    EnvConfig,
    GoalConfig,
    PybulletConfig,
    RootConfig,
    ScenarioConfig,
    ShieldConfig,
)
from herdctl.control.config import (
    CBFConfig,
    ConvergenceConfig,
    DriveConfig,
    NominalConfig,
    QPConfig,
    RushConfig,
    SafetyConfig,
    StrombomConfig,
)
from herdctl.env import ObservationConfig, TerminationConfig, rewards
from herdctl.env.config import (
    CentringConfig,
    CentroidConfig,
    DroneCattleSpacingConfig,
    DroneDroneSpacingConfig,
    RewardConfig,
    RewardWeightsConfig,
    RingConfig,
    SimpleSpacingConfig,
    TerminalBonusConfig,
    paper_reward,
)
from herdctl.errors import ConfigError
from herdctl.evaluate.config import EvalConfig
from herdctl.train.config import AlgoConfig, LogConfig, PeriodicEvalConfig, PretrainConfig, TrainConfig
from herdctl.train.launch import train

# One level at the smallest budget the suite trains: a few PPO updates.
FEW_UPDATES = (*TINY_TRAIN, "seed=3", "curriculum.budget_scale=0.00005", "curriculum.stop_level=0")


@dataclass(frozen=True)
@defaults.conf_defaults("group.inner")
class Inner:
    """A toy schema nested in :class:`Toy`; its defaults: the composed config's ``group.inner``."""

    n: int


@dataclass(frozen=True)
@defaults.conf_defaults("group")
class Toy:
    """A toy schema whose defaults are the group ``group`` of a tree the test writes."""

    size: int
    rate: float
    sizes: tuple[int, ...]
    inner: Inner
    base: str
    missing: int
    own: str = "kept"  # a default written in the class body stays


def _weights(cfg: dict, run_dir: Path) -> list[th.Tensor]:
    from omegaconf import OmegaConf

    train(OmegaConf.create(cfg), run_dir, argv=["test"])
    model = PPO.load(run_dir / "checkpoints" / "final.zip", device="cpu")
    return [p.detach().clone() for p in model.policy.parameters()]


def test_the_yaml_defaults_and_the_python_defaults_train_the_same_weights(tmp_path: Path) -> None:
    """The default config composed from conf/, and the same config with its algo, train, obs, reward and
    shield groups left to the schemas' defaults (only the keys the smoke experiment and the tiny budget set
    kept; the groups a curriculum level overrides stay whole, since a level's overrides need their keys):
    the same seed trains the same weights, so a Python caller gets the README's setup."""
    composed = to_container(compose(list(FEW_UPDATES)))
    smoke = to_container(compose(["+experiment=smoke"]))
    default = to_container(compose([]))
    python = dict(composed)
    for group in ("algo", "train", "obs", "reward", "shield"):
        set_here = {k for k in composed[group] if composed[group][k] != default[group].get(k)}
        set_here |= {k for k in smoke[group] if smoke[group][k] != default[group].get(k)}
        python[group] = {k: composed[group][k] for k in sorted(set_here)}
    assert len(python["algo"]) < len(composed["algo"])  # most algo keys are left to the schema
    assert python["reward"] == {} and python["shield"] == {}  # every reward and shield key, too
    yaml_weights = _weights(composed, tmp_path / "yaml")
    python_weights = _weights(python, tmp_path / "python")
    assert len(yaml_weights) == len(python_weights)
    assert all(th.equal(a, b) for a, b in zip(yaml_weights, python_weights, strict=True))


def test_a_schema_takes_each_default_from_the_preset_the_defaults_list_picks(
    tmp_path: Path, monkeypatch
) -> None:
    """conf_defaults: a key missing from a mapping (a config saved before the key existed) takes the value
    of the preset conf/config.yaml picks for the group, its own defaults list followed (a base preset
    merged first), converted as from_mapping converts; a key the composed config lacks is named."""
    (tmp_path / "group").mkdir()
    (tmp_path / "config.yaml").write_text("defaults:\n  - group: toy\n  - _self_\nseed: 0\n")
    (tmp_path / "group" / "base.yaml").write_text("size: 1\nbase: from base\ninner:\n  n: 4\n")
    (tmp_path / "group" / "toy.yaml").write_text(
        "defaults:\n  - base\n  - _self_\nsize: 3\nrate: 2  # [Hz]\nsizes: [1, 2]\ninner:\n  n: 5\n"
    )
    (tmp_path / "group" / "other.yaml").write_text("size: 9\n")
    monkeypatch.setattr(defaults, "herdctl_conf_dir", lambda: tmp_path)

    toy = mapping.from_mapping(Toy, {"size": 4, "missing": 1, "inner": {}})
    assert (toy.size, toy.rate, toy.sizes, toy.inner, toy.own) == (4, 2.0, (1, 2), Inner(5), "kept")
    assert toy.base == "from base" and isinstance(toy.rate, float)
    assert defaults.default_values("group", preset="group/other") == {"size": 9}
    with pytest.raises(ConfigError, match=r"the default config has no key group.missing: Toy takes its"):
        Toy()


def test_the_default_preset_is_the_one_conf_config_yaml_picks(tmp_path: Path, monkeypatch) -> None:
    """Which preset a schema's defaults come from is conf/config.yaml's choice, not one the code names: a
    tree whose defaults list picks shield=full and reward=authors gives ShieldConfig() and RewardConfig()
    those presets (authors.yaml's own defaults list merged onto paper.yaml)."""
    shutil.copytree(location.herdctl_conf_dir(), tmp_path / "conf")
    root = tmp_path / "conf" / "config.yaml"
    text = root.read_text()
    assert "  - shield: drones" in text and "  - reward: ring" in text
    root.write_text(
        text.replace("  - shield: drones", "  - shield: full").replace(
            "  - reward: ring", "  - reward: authors"
        )
    )
    monkeypatch.setattr(defaults, "herdctl_conf_dir", lambda: tmp_path / "conf")
    assert (ShieldConfig().drones, ShieldConfig().cattle) == (True, True)
    reward = RewardConfig()
    assert (reward.preset, reward.drone_cattle.a, reward.drone_cattle.b) == ("authors", 1.2, 2.1)


def test_the_reward_functions_take_the_paper_presets_values(tmp_path: Path, monkeypatch) -> None:
    """Called with the distance alone, the reward functions use conf/reward/paper.yaml's values (the one
    place they are written): equal to passing that preset's parameters, and changed with the file."""
    paper = paper_reward()
    dd = {f: getattr(paper.drone_drone, f) for f in ("d_star", "sigma", "r_coll", "p_coll", "r_l", "r_max")}
    dc = {f: getattr(paper.drone_cattle, f) for f in ("a", "b", "c", "k", "d", "r0", "lam")}
    r = np.linspace(0.0, 9.0, 91)
    assert np.array_equal(rewards.drone_drone_spacing(r), rewards.drone_drone_spacing(r, **dd))
    assert np.array_equal(rewards.drone_cattle_spacing(r), rewards.drone_cattle_spacing(r, **dc))
    assert rewards.drone_drone_long_range(paper.drone_drone.r_max) == pytest.approx(-1.0)

    shutil.copytree(location.herdctl_conf_dir(), tmp_path / "conf")
    preset = tmp_path / "conf" / "reward" / "paper.yaml"
    text = preset.read_text()
    assert "  r_max: 5.0 " in text
    preset.write_text(text.replace("  r_max: 5.0 ", "  r_max: 9.5 ", 1))
    monkeypatch.setattr(defaults, "herdctl_conf_dir", lambda: tmp_path / "conf")
    paper_reward.cache_clear()
    try:
        assert rewards.drone_drone_long_range(9.5) == pytest.approx(-1.0)
    finally:
        paper_reward.cache_clear()


def test_a_users_tree_changes_the_composed_config_not_the_schemas_defaults(
    tmp_path: Path, monkeypatch
) -> None:
    shutil.copytree(location.herdctl_conf_dir(), tmp_path / "conf")
    ppo = tmp_path / "conf" / "algo" / "ppo.yaml"
    ppo.write_text(ppo.read_text().replace("n_epochs: 3 ", "n_epochs: 7 ", 1))
    monkeypatch.setenv(location.CONF_ENV_VAR, str(tmp_path / "conf"))
    assert compose([]).algo.n_epochs == 7
    assert AlgoConfig().n_epochs == defaults.default_values("algo")["n_epochs"] == 3


# Every schema of a config group: its key in the composed config and, for a preset the default config does
# not pick, that preset.
SCHEMAS = [
    (RootConfig, None, None),
    (EnvConfig, "env", None),
    (CattleConfig, "env.cattle", None),
    (GroupObjectiveConfig, "env.cattle.group_objective", None),
    (GrazingConfig, "env.cattle.grazing", None),
    (PanicConfig, "env.cattle.panic", None),
    (LaggardsConfig, "env.cattle.laggards", None),
    (DroneConfig, "env.drone", None),
    (PybulletConfig, "env.pybullet", None),
    (ScenarioConfig, "env.scenario", None),
    (GoalConfig, "env.goal", None),
    (DronesConfig, "drones", None),
    (ShieldConfig, "shield", None),
    (ObservationConfig, "obs", None),
    (RewardConfig, "reward", None),
    (RewardWeightsConfig, "reward.weights", None),
    (CentroidConfig, "reward.centroid", None),
    (DroneCattleSpacingConfig, "reward.drone_cattle", None),
    (DroneDroneSpacingConfig, "reward.drone_drone", None),
    (SimpleSpacingConfig, "reward.drone_drone_simple", None),
    (CentringConfig, "reward.centring", None),
    (RingConfig, "reward.ring", None),
    (TerminalBonusConfig, "reward.terminal", None),
    (TerminationConfig, "termination", None),
    (AlgoConfig, "algo", None),
    (TrainConfig, "train", None),
    (PretrainConfig, "train.pretrain", None),
    (PeriodicEvalConfig, "train.eval", None),
    (LogConfig, "train.log", None),
    (EvalConfig, "eval", None),
    (CBFConfig, "controller", "controller/cbf"),
    (NominalConfig, "controller.nominal", "controller/cbf"),
    (ConvergenceConfig, "controller.convergence", "controller/cbf"),
    (DriveConfig, "controller.drive", "controller/cbf"),
    (SafetyConfig, "controller.safety", "controller/cbf"),
    (QPConfig, "controller.qp", "controller/cbf"),
    (StrombomConfig, "controller", "controller/strombom"),
    (RushConfig, "controller", "controller/rush"),
]


@functools.cache
def _hydra_composed(preset: str | None) -> dict:
    """The config Hydra composes from herdctl's tree (with ``group=name`` for a preset), unresolved."""
    from omegaconf import OmegaConf

    return OmegaConf.to_container(compose([] if preset is None else [preset.replace("/", "=", 1)]))


# The presets a schema names, and the paper preset the reward functions read (env.config.paper_reward).
PRESETS = [None, "reward/paper", *sorted({p for _, _, p in SCHEMAS if p})]


@pytest.mark.parametrize("preset", PRESETS)
def test_the_schemas_read_the_config_hydra_composes(preset) -> None:
    """default_values follows the defaults lists as Hydra does: the whole default config (and each preset a
    schema names) read from the YAML equals Hydra's composition, key for key."""
    assert defaults.default_values(preset=preset) == _hydra_composed(preset)


@pytest.mark.parametrize(("cls", "key", "preset"), SCHEMAS, ids=[s.__name__ for s, _, _ in SCHEMAS])
def test_every_schemas_python_default_is_the_composed_default(cls, key, preset) -> None:
    """A schema made with no arguments is the composed default config's mapping at its key (so Python and
    ``herdctl train`` with no overrides run the same setup); every key there is a field, and no field has a
    default written in the code (each is read from the YAML)."""
    written = _hydra_composed(preset)
    for part in key.split(".") if key else ():
        written = written[part]
    if cls is RootConfig:  # the root config's own keys beside the groups' mappings
        written = {f.name: written[f.name] for f in dataclasses.fields(cls)}
    if cls in (CBFConfig, StrombomConfig, RushConfig):
        assert written.pop("name") == preset.split("/")[1]  # which controller the group entry builds
    fields = dataclasses.fields(cls)
    assert {f.name for f in fields} == set(written)
    literal = [f.name for f in fields if f.default is not dataclasses.MISSING or not _reads_yaml(f)]
    assert literal == []
    assert cls() == mapping.from_mapping(cls, written, key or "")


def _reads_yaml(f: dataclasses.Field) -> bool:
    factory = f.default_factory
    return isinstance(factory, functools.partial) and factory.func is defaults._preset_default
