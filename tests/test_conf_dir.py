"""Which conf/ tree herdctl reads: a user's own (--config-dir, $HERDCTL_CONF_DIR), else herdctl's."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest
import yaml

from herdctl.cli import main
from herdctl.config.hydra import compose
from herdctl.config.location import CONF_ENV_VAR, conf_dir

REPO_CONF = Path(__file__).resolve().parent.parent / "conf"


def _user_tree(folder: Path, gamma: float) -> Path:
    """A copy of herdctl's conf/ with one value changed (algo.gamma)."""
    shutil.copytree(REPO_CONF, folder)
    ppo = folder / "algo" / "ppo.yaml"
    text = ppo.read_text()
    assert "gamma: 0.995 " in text
    ppo.write_text(text.replace("gamma: 0.995 ", f"gamma: {gamma} ", 1))
    return folder


def _composed_gamma(capsys: pytest.CaptureFixture[str], args: list[str]) -> float:
    capsys.readouterr()
    assert main([*args, "config"]) == 0
    return yaml.safe_load(capsys.readouterr().out)["algo"]["gamma"]


@pytest.fixture(autouse=True)
def _no_user_tree(monkeypatch: pytest.MonkeyPatch) -> None:
    """No $HERDCTL_CONF_DIR from outside; whatever a test (or --config-dir) sets is undone after it."""
    monkeypatch.setenv(CONF_ENV_VAR, "")  # recorded, so that teardown removes what --config-dir sets
    monkeypatch.delenv(CONF_ENV_VAR)


def test_without_a_user_tree_the_source_checkout_reads_its_conf() -> None:
    assert conf_dir() == REPO_CONF
    assert compose([]).algo.gamma == 0.995


def test_the_variable_and_the_option_pick_a_users_tree(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    by_variable = _user_tree(tmp_path / "by-variable", 0.9)
    by_option = _user_tree(tmp_path / "by-option", 0.8)
    monkeypatch.setenv(CONF_ENV_VAR, str(by_variable))
    assert conf_dir() == by_variable and compose([]).algo.gamma == 0.9
    assert _composed_gamma(capsys, []) == 0.9
    # The option wins over the variable, and sets it for the processes a sweep starts.
    assert _composed_gamma(capsys, ["--config-dir", str(by_option)]) == 0.8
    assert conf_dir() == by_option.resolve()


def test_a_tree_without_config_yaml_is_refused_by_name(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["--config-dir", str(tmp_path), "config"]) == 2
    assert f"--config-dir {tmp_path} has no config.yaml" in capsys.readouterr().err
    monkeypatch.setenv(CONF_ENV_VAR, str(tmp_path))
    assert main(["config"]) == 2
    assert f"{CONF_ENV_VAR}={tmp_path} has no config.yaml" in capsys.readouterr().err
    assert main(["train", "--config-dir", str(REPO_CONF)]) == 2  # Hydra's spelling, after the command
    assert "--config-dir goes before the command" in capsys.readouterr().err


def test_a_repeated_compose_is_a_copy_and_an_edited_tree_composes_again(tmp_path, monkeypatch) -> None:
    """compose caches by tree, files and overrides: a hit is a copy the caller may change, and a file of the
    tree edited since composes afresh; a bad override fails every time."""
    from herdctl.errors import ConfigError

    tree = _user_tree(tmp_path / "conf", gamma=0.9)
    monkeypatch.setenv(CONF_ENV_VAR, str(tree))
    first = compose(["seed=5"])
    again = compose(["seed=5"])
    assert again == first and again is not first
    again.algo.gamma = 0.5  # the caller's own copy
    assert compose(["seed=5"]).algo.gamma == 0.9 and first.algo.gamma == 0.9
    ppo = tree / "algo" / "ppo.yaml"
    ppo.write_text(ppo.read_text().replace("gamma: 0.9 ", "gamma: 0.85 ", 1))
    assert compose(["seed=5"]).algo.gamma == 0.85
    for _ in range(2):
        with pytest.raises(ConfigError, match="seed"):
            compose(["seed=abc"])
