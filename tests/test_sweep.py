"""Sweeps: ``herdctl train -m`` through the joblib launcher (the default) and submitit_local, one run folder
per job, sweep.json, a failing job that loses none of the others, and the Slurm launcher config."""

from __future__ import annotations

import json
import os
import re
import sys
from pathlib import Path

import pytest
from omegaconf import DictConfig

from herdctl.config.hydra import OUTCOMES_DIR, run_hydra
from herdctl.config.location import CONF_ENV_VAR, conf_dir
from herdctl.errors import HerdctlError
from herdctl.registry import compare_runs, scan_runs
from herdctl.tracking import RunFolder
from herdctl.tracking.formats import SWEEP_JOB_KEYS, SWEEP_JOBS
from herdctl.train.launch import train_from_args

# The smoke experiment cut to ~37k agent-steps: a few seconds a job. One torch thread per job, as two jobs
# share this machine's two cores (two threads each would oversubscribe them several times over).
TINY = [
    "+experiment=smoke",
    "curriculum.budget_scale=0.0002",
    "train.trajectory_every=0",
    "algo.torch_threads=1",
]


def _sweep_index(runs: Path) -> tuple[Path, dict]:
    (index,) = runs.glob("sweeps/*/*/sweep.json")
    return index.parent, json.loads(index.read_text())


def test_a_joblib_sweep_runs_jobs_apart_and_a_failing_job_loses_none(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(tmp_path)
    # drones.max=4 with drones.min=8 is a combination only the sweep makes (each value passes validation
    # with the others' first), so it fails inside its job, after the others have started.
    short = [*TINY, "curriculum.budget_scale=0.00005"]
    with pytest.raises(HerdctlError, match=r"1 of 4 sweep jobs failed: .*drones.min=8 is out of range"):
        train_from_args(["-m", *short, "drones.max=12,4", "drones.min=4,8"])

    sweep, index = _sweep_index(tmp_path / "runs")
    assert not (sweep / OUTCOMES_DIR).exists()  # the jobs' outcome files were read back and removed
    jobs = index[SWEEP_JOBS]
    assert all(tuple(j) == SWEEP_JOB_KEYS for j in jobs)  # the schema the report and registry read
    assert [j["status"] for j in jobs] == ["completed", "completed", "completed", "failed"]
    ok, failed = jobs[0], jobs[3]
    assert ok["run_dir"] == str(sweep / "0") and failed["run_dir"] == str(sweep / "3")
    assert "drones.max=12" in ok["overrides"] and ok["error"] is None
    assert ok["result"]["level"] == 7 and ok["result"]["agent_steps"] > 3_000
    assert Path(ok["result"]["checkpoint"]).is_file()
    assert "drones.min=8 is out of range" in failed["error"]
    assert not (sweep / "3").exists()  # the failed job left no half-made run folder

    # Each job's log says how many of the sweep's jobs are done (whichever worker ran the others).
    done = []
    for k in range(3):
        text = (sweep / str(k) / "herdctl.log").read_text()
        found = re.search(r"sweep: (\d) of 4 jobs done; (.*) completed", text)
        assert found and "drones.max=" in found.group(2), k
        done.append(int(found.group(1)))
    assert len(set(done)) == 3 and max(done) <= 4

    good = RunFolder.open(sweep / "0")
    assert good.manifest.pid != os.getpid()  # joblib ran the job in a worker process
    assert list(good.manifest.argv) == sys.argv  # the command line as typed, not herdctl's additions to it
    assert good.effective_status == "completed"

    records = {r.path: r for r in scan_runs(tmp_path / "runs").records}
    assert {r.status for r in records.values()} == {"completed"} and len(records) == 3
    assert records[sweep / "0"].sweep == sweep and records[sweep / "0"].level == 7


def test_a_submitit_local_sweep_makes_one_run_per_job(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(tmp_path)
    short = [*TINY, "curriculum.budget_scale=0.00005"]  # ~1/4 of TINY's steps: what counts is who ran them
    outcomes = train_from_args(["-m", "hydra/launcher=submitit_local", *short, "seed=0,1"])
    assert [o.ok for o in outcomes] == [True, True]

    sweep, index = _sweep_index(tmp_path / "runs")
    assert [j["status"] for j in index["jobs"]] == ["completed", "completed"]
    assert (sweep / ".submitit").is_dir()  # submitit, not joblib, ran them
    a, b = sorted(scan_runs(tmp_path / "runs").records, key=lambda r: r.manifest.seed)
    assert (a.manifest.seed, b.manifest.seed) == (0, 1) and a.status == b.status == "completed"
    assert list(a.manifest.argv) == sys.argv  # not submitit's own job script
    assert dict(compare_runs([a, b]).differences) == {"seed": (0, 1)}


@pytest.fixture
def toy_conf(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """A conf/ tree whose sweeps go through the joblib launcher, as herdctl's own does."""
    root = tmp_path / "conf"
    root.mkdir()
    (root / "config.yaml").write_text(
        f"""
defaults:
  - override hydra/launcher: joblib
  - _self_
name: toy
seed: 0
hydra:
  sweep:
    dir: {tmp_path}/sweeps/${{now:%H-%M-%S-%f}}
    subdir: ${{hydra.job.num}}
  job:
    name: herdctl
    chdir: false
"""
    )
    monkeypatch.setenv(CONF_ENV_VAR, str(root))
    return tmp_path


def _toy_task(cfg: DictConfig, out: Path) -> dict:
    if cfg.seed == 1:
        raise RuntimeError("diverged")
    return {"pid": os.getpid(), "seed": cfg.seed}


def test_outcomes_come_back_from_joblib_workers_in_job_order(toy_conf: Path) -> None:
    outcomes = run_hydra(_toy_task, ["-m", "seed=0,1,2"], lambda cfg: None)
    assert [o.ok for o in outcomes] == [True, False, True]
    assert outcomes[1].error == "RuntimeError: diverged"
    assert [o.value["seed"] for o in outcomes if o.ok] == [0, 2]
    assert all(o.value["pid"] != os.getpid() for o in outcomes if o.ok)  # worker processes
    assert [Path(o.output_dir).name for o in outcomes] == ["0", "1", "2"]


def test_sweeps_default_to_joblib_with_one_job_per_core() -> None:
    from hydra import compose, initialize_config_dir

    with initialize_config_dir(config_dir=str(conf_dir()), version_base="1.3"):
        cfg = compose("config", return_hydra_config=True)
    assert cfg.hydra.launcher._target_.endswith("JoblibLauncher")
    assert cfg.hydra.launcher.n_jobs == -1  # joblib: all cores


@pytest.mark.filterwarnings(r"ignore:\s*'hydra/launcher/submitit_slurm' is validated")  # as herdctl hides it
def test_the_slurm_launcher_config_reaches_sbatch(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """conf/hydra/launcher/submitit_slurm.yaml, through the real launcher, up to the sbatch script."""
    import submitit
    from hydra import compose, initialize_config_dir
    from hydra.core.utils import setup_globals
    from hydra.utils import instantiate
    from submitit.slurm.slurm import SlurmExecutor

    class Submitted(Exception):
        pass

    def capture(executor, fn, *args):
        raise Submitted(executor)

    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(SlurmExecutor, "affinity", classmethod(lambda cls: 1))  # no srun on this machine
    monkeypatch.setattr(submitit.AutoExecutor, "map_array", capture)
    setup_globals()
    overrides = [
        "hydra/launcher=submitit_slurm",
        "hydra.launcher.partition=cpu-long",
        "hydra.launcher.timeout_min=30",
        "hydra.launcher.mem_gb=6",
        "algo.torch_threads=3",
    ]
    with initialize_config_dir(config_dir=str(conf_dir()), version_base="1.3"):
        cfg = compose("config", overrides=overrides, return_hydra_config=True)
    launcher = instantiate(cfg.hydra.launcher)
    launcher.setup(hydra_context=None, task_function=lambda c: None, config=cfg)
    with pytest.raises(Submitted) as submitted:
        launcher.launch([["seed=0"], ["seed=1"]], initial_job_idx=0)
    sbatch = submitted.value.args[0]._executor._make_submission_file_text("herdctl", "uid")
    for line in ("--partition=cpu-long", "--time=30", "--cpus-per-task=3", "--mem=6GB", "--nodes=1"):
        assert f"#SBATCH {line}\n" in sbatch, sbatch


def test_sweep_jobs_get_one_torch_thread_one_env_process_and_plain_progress_unless_told(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    import herdctl.train.launch as launch

    seen: list[list[str]] = []
    monkeypatch.setattr(launch, "run_hydra", lambda task, args, validate: seen.append(list(args)) or [])
    launch.train_from_args(["-m", "seed=0,1"])
    launch.train_from_args(["-m", "seed=0,1", "algo.torch_threads=2", "algo.env_processes=2"])
    launch.train_from_args(["seed=0"])
    plain = "train.display=plain"
    assert seen[0] == ["-m", "seed=0,1", "algo.torch_threads=1", "algo.env_processes=1", plain]
    assert seen[1] == ["-m", "seed=0,1", "algo.torch_threads=2", "algo.env_processes=2", plain]
    assert seen[2] == ["seed=0"]  # a single run keeps the config's threads and processes
