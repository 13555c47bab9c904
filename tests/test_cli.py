"""The CLI: help, version, and one-line errors with a non-zero exit (tracebacks only with --debug)."""

from __future__ import annotations

import subprocess
import sys

import pytest

from herdctl import __version__
from herdctl.cli import main
from herdctl.errors import ConfigError


def test_version(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["--version"]) == 0
    assert capsys.readouterr().out.strip() == f"herdctl {__version__}"


def test_help_lists_the_commands(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["--help"]) == 0
    out = capsys.readouterr().out
    assert "config" in out and "--version" in out and "--debug" in out


def test_config_prints_the_composed_yaml(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["config", "env.cattle.count=24", "seed=5"]) == 0
    out = capsys.readouterr().out
    assert "count: 24" in out and "seed: 5" in out


def test_config_error_is_one_line_and_exits_non_zero(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["config", "drones.min=9", "drones.max=5"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0
    assert err == "error: drones.min=9 is out of range: allowed <= drones.max (5)"


def test_debug_shows_the_exception() -> None:
    with pytest.raises(ConfigError):
        main(["--debug", "config", "env.backend=warp"])


def test_unknown_command_is_a_usage_error(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["frobnicate"]) != 0
    assert "No such command" in capsys.readouterr().err


def test_console_script_exit_code_and_no_traceback() -> None:
    proc = subprocess.run(
        [sys.executable, "-m", "herdctl.cli", "config", "env.cattle.count=-1"],
        capture_output=True,
        text=True,
        check=False,
    )
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr
    assert "env.cattle.count=-1" in proc.stderr
