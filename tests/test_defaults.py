"""Each default is written once, in conf/: the schemas take theirs from the YAML presets they name."""

from __future__ import annotations

import dataclasses
import shutil
from dataclasses import dataclass
from pathlib import Path

import pytest
import torch as th
from conftest import TINY_TRAIN
from stable_baselines3 import PPO

from herdctl import config
from herdctl.config import (
    CattleConfig,
    DroneConfig,
    DronesConfig,
    PanicConfig,
    PybulletConfig,
    RootConfig,
    ScenarioConfig,
)
from herdctl.configuration import compose, to_container
from herdctl.control.config import CBFConfig, RushConfig, SafetyConfig, StrombomConfig
from herdctl.env import ObservationConfig, TerminationConfig
from herdctl.errors import ConfigError
from herdctl.evaluate.config import EvalConfig
from herdctl.train.config import AlgoConfig, TrainConfig
from herdctl.train.trainer import train

# One level at the smallest budget the suite trains: a few PPO updates.
FEW_UPDATES = (*TINY_TRAIN, "seed=3", "curriculum.budget_scale=0.00005", "curriculum.stop_level=0")


@dataclass(frozen=True)
@config.conf_defaults("group/toy", "inner")
class Inner:
    """A toy schema nested in :class:`Toy`; its defaults: conf/group/toy.yaml's ``inner``."""

    n: int


@dataclass(frozen=True)
@config.conf_defaults("group/toy")
class Toy:
    """A toy schema whose defaults are conf/group/toy.yaml of a tree the test writes."""

    size: int
    rate: float
    sizes: tuple[int, ...]
    inner: Inner
    missing: int
    own: str = "kept"  # a default written in the class body stays


def _weights(cfg: dict, run_dir: Path) -> list[th.Tensor]:
    from omegaconf import OmegaConf

    train(OmegaConf.create(cfg), run_dir, argv=["test"])
    model = PPO.load(run_dir / "checkpoints" / "final.zip", device="cpu")
    return [p.detach().clone() for p in model.policy.parameters()]


def test_the_yaml_defaults_and_the_python_defaults_train_the_same_weights(tmp_path: Path) -> None:
    """The default config composed from conf/, and the same config with its algo and train groups left
    to the schemas' defaults (only the keys the smoke experiment and the tiny budget set kept):
    the same seed trains the same weights, so a Python caller gets the README's setup."""
    composed = to_container(compose(list(FEW_UPDATES)))
    smoke = to_container(compose(["+experiment=smoke"]))
    default = to_container(compose([]))
    python = dict(composed)
    for group in ("algo", "train"):
        set_here = {k for k in composed[group] if composed[group][k] != default[group].get(k)}
        set_here |= {k for k in smoke[group] if smoke[group][k] != default[group].get(k)}
        python[group] = {k: composed[group][k] for k in sorted(set_here)}
    assert len(python["algo"]) < len(composed["algo"])  # most algo keys are left to the schema
    yaml_weights = _weights(composed, tmp_path / "yaml")
    python_weights = _weights(python, tmp_path / "python")
    assert len(yaml_weights) == len(python_weights)
    assert all(th.equal(a, b) for a, b in zip(yaml_weights, python_weights, strict=True))


def test_a_schema_takes_each_default_from_its_preset(tmp_path: Path, monkeypatch) -> None:
    """conf_defaults: a key missing from a mapping (a config saved before the key existed) takes the
    preset's value, converted as from_mapping converts; a preset without the key is named."""
    (tmp_path / "group").mkdir()
    (tmp_path / "config.yaml").write_text("seed: 0\n")
    (tmp_path / "group" / "toy.yaml").write_text("size: 3\nrate: 2  # [Hz]\nsizes: [1, 2]\ninner:\n  n: 5\n")
    monkeypatch.setattr(config, "herdctl_conf_dir", lambda: tmp_path)

    toy = config.from_mapping(Toy, {"size": 4, "missing": 1, "inner": {}})
    assert (toy.size, toy.rate, toy.sizes, toy.inner, toy.own) == (4, 2.0, (1, 2), Inner(5), "kept")
    assert isinstance(toy.rate, float)
    with pytest.raises(ConfigError, match=r"conf/group/toy.yaml has no key missing: Toy takes its defaults"):
        Toy()


def test_a_users_tree_changes_the_composed_config_not_the_schemas_defaults(
    tmp_path: Path, monkeypatch
) -> None:
    shutil.copytree(config.herdctl_conf_dir(), tmp_path / "conf")
    ppo = tmp_path / "conf" / "algo" / "ppo.yaml"
    ppo.write_text(ppo.read_text().replace("n_epochs: 3 ", "n_epochs: 7 ", 1))
    monkeypatch.setenv(config.CONF_ENV_VAR, str(tmp_path / "conf"))
    assert compose([]).algo.n_epochs == 7
    assert AlgoConfig().n_epochs == config.preset_values("algo/ppo")["n_epochs"] == 3


@pytest.mark.parametrize(
    ("schema", "preset", "key"),
    [
        (AlgoConfig, "algo/ppo", None),
        (TrainConfig, "train/default", None),
        (ObservationConfig, "obs/default", None),
        (TerminationConfig, "termination/default", None),
        (CattleConfig, "env/cattle/still", None),
        (PanicConfig, "env/cattle/still", "panic"),
        (DroneConfig, "env/default", "drone"),
        (PybulletConfig, "env/default", "pybullet"),
        (ScenarioConfig, "env/default", "scenario"),
        (DronesConfig, "drones/paper", None),
        (RootConfig, "config", None),
        (CBFConfig, "controller/cbf", None),
        (SafetyConfig, "controller/cbf", "safety"),
        (StrombomConfig, "controller/strombom", None),
        (RushConfig, "controller/rush", None),
        (EvalConfig, "eval/paper", None),
    ],
)
def test_every_schema_key_is_named_in_its_preset(schema, preset, key) -> None:
    """A schema made with no arguments reads every field from its preset (a key missing there is an error,
    so no default is left to the code), and its values are the ones the preset writes."""
    made = schema()
    written = dict(config.preset_values(preset, key))
    if schema is RootConfig:  # the root config's own keys beside its group choices and Hydra's settings
        written = {"seed": written["seed"]}
    if preset.startswith("controller/") and key is None:
        assert written.pop("name") == preset.split("/")[1]  # which controller the group entry builds
    assert {f.name for f in dataclasses.fields(made)} == set(written)
    assert made == config.from_mapping(schema, written, preset)
