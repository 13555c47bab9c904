"""The CLI as a new user meets it: shell completion, help that lists conf/'s groups and shows defaults, and
one-line errors that keep Hydra's presets and call a type error a type error."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
from typer.testing import CliRunner

from herdctl.cli import app, main
from herdctl.config.hydra import ConfigGroup, config_groups, override_completions
from herdctl.config.location import CONF_ENV_VAR

runner = CliRunner()
CONF = Path(__file__).resolve().parent.parent / "conf"


def _presets(group: str) -> list[str]:
    """What conf/<group>/ holds, read from the folder itself (not through herdctl)."""
    return sorted(p.stem for p in (CONF / group).glob("*.yaml"))


def test_root_help_offers_shell_completion() -> None:
    result = runner.invoke(app, ["--help"])
    assert result.exit_code == 0
    assert "--install-completion" in result.output and "--show-completion" in result.output


def test_show_completion_prints_a_script_for_herdctl() -> None:
    result = runner.invoke(app, ["--show-completion", "bash"], prog_name="herdctl")
    assert result.exit_code == 0
    assert "_HERDCTL_COMPLETE=complete_bash" in result.output
    assert "complete -o default -F _herdctl_completion herdctl" in result.output


def test_the_shell_completes_groups_and_presets_of_conf() -> None:
    env = {**os.environ, "_HERDCTL_COMPLETE": "complete_bash", "COMP_CWORD": "2"}
    for words, expected in (
        ("herdctl train rew", ["reward="]),
        ("herdctl eval env/cattle=", [f"env/cattle={p}" for p in _presets("env/cattle")]),
        ("herdctl config +experiment=sm", ["+experiment=smoke"]),
    ):
        proc = subprocess.run(
            [sys.executable, "-m", "herdctl.cli"],
            env={**env, "COMP_WORDS": words},
            capture_output=True,
            text=True,
            check=False,
        )
        assert proc.stdout.split() == expected, words


def test_config_groups_are_read_from_conf() -> None:
    groups = {g.name: g for g in config_groups()}
    assert groups["reward"].presets == tuple(_presets("reward"))
    assert groups["reward"].default == "ring"  # conf/config.yaml's defaults list
    assert groups["env/cattle"].presets == tuple(_presets("env/cattle"))
    assert groups["experiment"].default is None and groups["experiment"].override == "+experiment="
    assert "benchmark" not in groups  # herdctl benchmark's definitions, not presets
    assert "joblib" in groups["hydra/launcher"].presets


def test_config_groups_follow_a_changed_conf_tree(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    (tmp_path / "flavour").mkdir()
    for name in ("sweet", "sour"):
        (tmp_path / "flavour" / f"{name}.yaml").write_text("level: 1\n")
    (tmp_path / "config.yaml").write_text("defaults:\n  - flavour: sour\n  - _self_\nseed: 0\n")
    monkeypatch.setenv(CONF_ENV_VAR, str(tmp_path))
    flavour = next(g for g in config_groups() if g.name == "flavour")
    assert flavour == ConfigGroup("flavour", ("sour", "sweet"), "sour")
    result = runner.invoke(app, ["train", "--help"])
    assert result.exit_code == 0
    assert "flavour=" in result.output and "sour*, sweet" in result.output
    assert "reward=" not in result.output


def test_override_completions() -> None:
    groups = [
        ConfigGroup("reward", ("authors", "paper", "ring"), "ring"),
        ConfigGroup("ablation", ("a",), None),
    ]
    assert override_completions("re", groups) == ["reward="]
    assert override_completions("reward=r", groups) == ["reward=ring"]
    assert override_completions("+abl", groups) == ["+ablation="]
    assert override_completions("+ablation=", groups) == ["+ablation=a"]
    assert override_completions("seed=", groups) == []


@pytest.mark.parametrize("command", ["train", "eval", "config"])
def test_help_lists_every_group_with_its_presets_and_default(command: str) -> None:
    result = runner.invoke(app, [command, "--help"], terminal_width=200)
    assert result.exit_code == 0
    out = result.output
    assert "Config groups" in out
    after = out.split("Config groups", 1)[1]
    rows = dict(
        line.split(maxsplit=1) for line in after.splitlines() if line.split()[:1] and "=" in line.split()[0]
    )
    assert rows["reward="] == "authors, drive, paper, ring*"  # every conf/reward/ preset, the default starred
    assert rows["shield="] == ", ".join(p + "*" * (p == "drones") for p in _presets("shield"))
    assert "controller=" in out and "cbf, random, rl*, rush" in out
    assert "+experiment=" in out and "paper, smoke" in out


def test_help_keeps_bracketed_defaults() -> None:
    report = runner.invoke(app, ["report", "--help"], terminal_width=200).output
    assert "[default: <folder>/report, or runs/reports/<time>]" in report
    assert "[default: 8]" in report
    bench = runner.invoke(app, ["benchmark", "--help"], terminal_width=200).output
    assert "[default: runs/benchmarks]" in bench


def _one_line_error(args: list[str], capsys: pytest.CaptureFixture[str]) -> str:
    assert main(args) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0, err
    return err


@pytest.mark.parametrize(
    ("args", "expected"),
    [
        (
            ["train", "reward=rings"],
            "error: In 'config': Could not find 'reward/rings': allowed authors, drive, paper, ring",
        ),
        (["eval", "controller=cbff"], "Could not find 'controller/cbff': allowed cbf, random, rl, rush"),
        (["train", "--cfg", "job", "shield=ful"], "Could not find 'shield/ful': allowed drones, full, off"),
        (["config", "env/cattle=stil"], "allowed authors, grazing, laggards, moving, panic, still"),
        (["train", "reward=ring,paper"], "to sweep over it, add --multirun to your command line"),
    ],
)
def test_a_misspelled_group_keeps_the_presets(args, expected, capsys, tmp_path, monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)
    assert expected in _one_line_error(args, capsys)
    assert not (tmp_path / "runs").exists()


@pytest.mark.parametrize(
    ("args", "expected"),
    [
        (["train", "seed=abc"], "error: seed='abc' has the wrong type: expected an integer, got a string"),
        (
            ["config", "seed=1.5"],
            "error: seed=1.5 has the wrong type: expected an integer, got a decimal number",
        ),
        (
            ["eval", "controller=cbf", "eval.episodes=x"],
            "error: eval.episodes='x' has the wrong type: expected an integer, got a string",
        ),
        (["eval", "controller=cbf", "seed=abc"], "error: seed='abc' has the wrong type: expected an integer"),
        (["train", "algo.gamma=high"], "error: algo.gamma='high' has the wrong type: expected a number"),
        (
            ["config", "env.cattle.group_objective.target=3"],
            "error: env.cattle.group_objective.target=3 has the wrong type: expected a list, got an integer",
        ),
    ],
)
def test_a_type_error_is_named_as_such(args, expected, capsys, tmp_path, monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)
    err = _one_line_error(args, capsys)
    assert err.startswith(expected), err
    assert "out of range" not in err
    assert not (tmp_path / "runs").exists()


def test_a_value_of_the_right_type_out_of_range_stays_a_range_error(capsys) -> None:
    assert _one_line_error(["config", "seed=-1"], capsys) == (
        "error: seed=-1 is out of range: allowed a non-negative integer"
    )
