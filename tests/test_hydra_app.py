"""Running tasks under @hydra.main: run folders, --cfg, multirun, and no half-made folders."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from omegaconf import DictConfig

from herdctl.config.hydra import run_hydra, split_args, sweep_variants
from herdctl.config.location import CONF_ENV_VAR
from herdctl.errors import ConfigError


@pytest.fixture
def conf(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """A tiny conf/ tree whose run folders land under tmp_path."""
    root = tmp_path / "conf"
    root.mkdir()
    runs = tmp_path / "runs"
    (root / "config.yaml").write_text(
        f"""
name: toy
seed: 0
size: 3
hydra:
  run:
    dir: {runs}/${{now:%Y-%m-%d}}/${{now:%H-%M-%S-%f}}-${{name}}
  sweep:
    dir: {runs}/sweeps/${{now:%H-%M-%S-%f}}-${{name}}
    subdir: ${{hydra.job.num}}
  job:
    name: herdctl
    chdir: false
"""
    )
    monkeypatch.setenv(CONF_ENV_VAR, str(root))
    return runs


def validate(cfg: DictConfig) -> None:
    if cfg.size < 0:
        raise ConfigError(f"size={cfg.size} is out of range: allowed >= 0")


def task(cfg: DictConfig, out: Path) -> int:
    if cfg.size == 99:  # a failure only the job sees
        raise ConfigError("size=99 cannot be built")
    (out / "result.json").write_text(json.dumps({"seed": cfg.seed, "size": cfg.size}))
    return int(cfg.seed) * 10 + int(cfg.size)


def test_single_run_gets_its_folder_with_hydra_files(conf: Path) -> None:
    (outcome,) = run_hydra(task, ["seed=4"], validate)
    assert outcome.ok and outcome.value == 43
    out = Path(outcome.output_dir)
    assert out.parent.parent == conf and out.name.endswith("-toy")
    assert json.loads((out / "result.json").read_text()) == {"seed": 4, "size": 3}
    assert (out / ".hydra" / "config.yaml").is_file()
    assert "seed=4" in (out / ".hydra" / "overrides.yaml").read_text()


def test_multirun_runs_every_combination(conf: Path) -> None:
    outcomes = run_hydra(task, ["-m", "seed=0,1", "size=1,2"], validate)
    assert sorted(o.value for o in outcomes) == [1, 2, 11, 12]
    assert all(o.ok for o in outcomes)
    assert len({o.output_dir for o in outcomes}) == 4


def test_bad_value_fails_before_any_folder_exists(conf: Path) -> None:
    with pytest.raises(ConfigError, match="size=-1 is out of range"):
        run_hydra(task, ["size=-1"], validate)
    with pytest.raises(ConfigError, match="size=-2 is out of range"):
        run_hydra(task, ["-m", "size=1,-2"], validate)  # a bad value anywhere in a sweep
    with pytest.raises(ConfigError, match="Could not override 'colour'"):
        run_hydra(task, ["colour=red"], validate)
    assert not conf.exists()


def test_a_failing_job_leaves_no_folder_and_does_not_stop_the_sweep(conf: Path) -> None:
    outcomes = run_hydra(task, ["-m", "size=1,99,2"], validate)
    assert [o.ok for o in outcomes] == [True, False, True]
    failed = outcomes[1]
    assert failed.error == "size=99 cannot be built"
    assert not Path(failed.output_dir).exists()


def test_cfg_job_prints_without_running(conf: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert run_hydra(task, ["--cfg", "job", "size=7"], validate) == []
    assert "size: 7" in capsys.readouterr().out
    assert not conf.exists()


def test_argument_errors_are_named() -> None:
    with pytest.raises(ConfigError, match=r"unknown option '--frobnicate'"):
        split_args(["--frobnicate"])
    with pytest.raises(ConfigError, match=r"--cfg 'everything' is unknown: allowed job, hydra, all"):
        split_args(["--cfg", "everything"])
    with pytest.raises(ConfigError, match=r"override 'seed' is not of the form key=value"):
        split_args(["seed"])


def test_sweep_variants_cover_every_value_once() -> None:
    variants = sweep_variants(["seed=0,1,2", "drones.max=8,12", "name=x"])
    assert variants[0] == ["seed=0", "drones.max=8", "name=x"]
    assert {v[0] for v in variants} == {"seed=0", "seed=1", "seed=2"}
    assert {v[1] for v in variants} == {"drones.max=8", "drones.max=12"}
    assert len(variants) == 1 + 2 + 1
