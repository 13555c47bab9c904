"""herdctl installed from its wheel, not from the source tree: the wheel carries conf/ as package data.

The wheel is built offline from a copy of the source (``pip wheel --no-build-isolation``, with the
setuptools of the dev extras), installed with ``--no-deps`` into a fresh virtual environment that borrows
this environment's packages (torch, SB3, Hydra ...) through a ``.pth`` file, and run from a folder that holds
no ``conf/``, with no ``PYTHONPATH``: what it composes can only come from the installed package.
"""

from __future__ import annotations

import json
import os
import shutil
import site
import subprocess
import sys
from pathlib import Path

import pytest
import yaml
from conftest import TINY_TRAIN

REPO = Path(__file__).resolve().parent.parent
# What the build reads: pyproject.toml names README.md as the long description.
SOURCES = ("pyproject.toml", "setup.py", "README.md", "herdctl", "conf")
# One level of the tiny training, at the smallest budget the suite trains.
SMOKE = (*TINY_TRAIN, "curriculum.budget_scale=0.00005", "curriculum.stop_level=0")


def _run(args: list[str], cwd: Path, env: dict[str, str]) -> subprocess.CompletedProcess[str]:
    done = subprocess.run(args, cwd=cwd, env=env, capture_output=True, text=True, timeout=300)
    detail = f"{done.stdout[-2000:]}\n{done.stderr}"
    assert done.returncode == 0, f"{args[:4]} failed ({done.returncode}):\n{detail}"
    return done


@pytest.fixture(scope="module")
def installed(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path, dict[str, str]]:
    """(the fresh environment's folder, a folder elsewhere to run in, the environment variables)."""
    tmp = tmp_path_factory.mktemp("wheel")
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "HERDCTL_CONF_DIR", "VIRTUAL_ENV")}
    # The fresh install has no numba cache, and compiling its loops took 50 s of this test's 68 (2026-12-16);
    # this test is about the package (conf inside it, the entry point, runs/ where it is started), and the
    # compiled loops are tested from the source tree, each against its NumPy reference.
    env["NUMBA_DISABLE_JIT"] = "1"
    source = tmp / "source"
    source.mkdir()
    for name in SOURCES:
        src = REPO / name
        if src.is_dir():
            shutil.copytree(src, source / name, ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
        else:
            shutil.copy2(src, source / name)
    dist = tmp / "dist"
    pip = [sys.executable, "-m", "pip", "--disable-pip-version-check", "--no-input"]
    _run([*pip, "wheel", "--no-deps", "--no-build-isolation", "--no-index", "-w", dist, source], tmp, env)
    (wheel,) = dist.glob("herdctl-*.whl")
    venv = tmp / "venv"
    _run([sys.executable, "-m", "venv", "--without-pip", venv], tmp, env)
    python = venv / "bin" / "python"
    purelib = _run([python, "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"], tmp, env)
    # This environment's packages, after the fresh one's own site-packages: the wheel's herdctl comes first.
    Path(purelib.stdout.strip(), "borrowed.pth").write_text("\n".join(site.getsitepackages()) + "\n")
    _run([python, *pip[1:], "install", "--no-deps", "--no-index", wheel], tmp, env)
    elsewhere = tmp / "elsewhere"
    elsewhere.mkdir()
    return venv, elsewhere, env


def test_the_wheel_ships_conf_inside_the_package(installed) -> None:
    venv, elsewhere, env = installed
    where = Path(_run([venv / "bin" / "herdctl", "config", "--where"], elsewhere, env).stdout.strip())
    assert where.name == "conf" and where.parent.name == "herdctl"
    assert where.is_relative_to(venv) and (where / "config.yaml").is_file()
    shipped = {p.relative_to(where) for p in where.rglob("*.yaml")}
    assert shipped == {p.relative_to(REPO / "conf") for p in (REPO / "conf").rglob("*.yaml")}
    composed = _run([venv / "bin" / "herdctl", "config", "+experiment=smoke"], elsewhere, env).stdout
    composed = yaml.safe_load(composed)
    assert composed["name"] == "smoke" and composed["algo"]["actor_net"] == [32, 32]


def test_the_installed_herdctl_trains_from_another_folder(installed) -> None:
    venv, elsewhere, env = installed
    out = _run([venv / "bin" / "herdctl", "train", *SMOKE], elsewhere, env).stdout
    (run,) = (elsewhere / "runs").glob("*/*-smoke")
    assert f"run {run}" in out
    manifest = json.loads((run / "manifest.json").read_text())
    assert manifest["status"] == "completed" and manifest["level_name"] == "formation-1"
    assert manifest["timesteps"] > 0 and manifest["cwd"] == str(elsewhere)
    assert (run / "checkpoints" / "final.zip").is_file() and (run / "logs" / "train.mcap").stat().st_size > 0
    assert yaml.safe_load((run / ".hydra" / "config.yaml").read_text())["curriculum"]["stop_level"] == 0
