"""herdctl eval with the safety shield: its columns, summary, manifest and MCAP; which shield a trained run
is evaluated under, including runs saved before the shield group (env.avoidance, herdctl 43b66e6)."""

from __future__ import annotations

import csv
import json
import zipfile
from pathlib import Path

import pytest

from herdctl.evaluate.command import evaluate
from herdctl.evaluate.plan import plan_evaluation
from herdctl.tracking import McapLogReader, RunFolder
from herdctl.tracking.checkpoint import STATE_ENTRY
from herdctl.tracking.formats import EPISODE_COLUMNS, HERD_COLUMNS, SHIELD_COLUMNS

SMALL = ["eval.drone_counts=[4]", "eval.episodes=2", "eval.episode_seconds=6", "eval.trajectory_episodes=0"]


def _rows(folder: Path) -> list[dict[str, str]]:
    with open(folder / "episodes.csv") as fh:
        return list(csv.DictReader(fh))


def test_a_shielded_rush_is_recorded_per_episode(tmp_path: Path) -> None:
    folder = evaluate(["controller=rush", "shield=full", *SMALL, f"out={tmp_path / 'rush'}"])
    rows = _rows(folder)
    assert list(rows[0]) == [*EPISODE_COLUMNS, *SHIELD_COLUMNS, *HERD_COLUMNS]
    for r in rows:
        assert r["shield"] == "full" and r["ending"] == "time_limit"
        assert int(r["unsafe_drone_steps"]) == 0 and int(r["unsafe_cow_steps"]) == 0
        assert 0 < int(r["interventions"]) <= int(r["steps"])
        assert int(r["intervened_drone_steps"]) >= int(r["interventions"])
        assert float(r["mean_change"]) > 0
    summary = json.loads((folder / "summary.json").read_text())
    assert summary["shield"] == "full" and summary["shield_config"]["cattle"] is True
    (row,) = summary["rows"]
    assert row["shield"] == "full" and row["unsafe_episodes"] == 0
    assert row["min_cow_distance"] == pytest.approx(min(float(r["min_cow_distance"]) for r in rows))
    assert row["interventions_mean"] == pytest.approx(sum(int(r["interventions"]) for r in rows) / 2)
    assert RunFolder.open(folder).manifest.extra["shield"] == "full"
    messages = [m.data for m in McapLogReader(folder / "logs" / "eval.mcap").iter_messages("/eval/episodes")]
    assert [m["shield"]["interventions"] for m in messages] == [int(r["interventions"]) for r in rows]
    assert max(max(v for v in m["series"]["shield_changed"] if v is not None) for m in messages) > 0


def test_without_the_shield_the_rush_is_unsafe_and_nothing_is_shielded(tmp_path: Path) -> None:
    rows = _rows(evaluate(["controller=rush", "shield=off", *SMALL, f"out={tmp_path / 'off'}"]))
    assert all(r["shield"] == "off" and int(r["interventions"]) == 0 for r in rows)
    assert all(r["collided"] == "True" for r in rows)


def _legacy_checkpoint(run: Path, target: Path, avoidance: bool) -> Path:
    """The run's final checkpoint as herdctl 43b66e6 saved it: env.avoidance, no shield group."""
    source = run / "checkpoints" / "final.zip"
    with zipfile.ZipFile(source) as old, zipfile.ZipFile(target, "w") as new:
        for item in old.infolist():
            data = old.read(item.filename)
            if item.filename == STATE_ENTRY:
                state = json.loads(data)
                state["config"].pop("shield")
                state["config"]["env"]["avoidance"] = {
                    "enabled": avoidance,
                    "safe_distance": 0.6,
                    "gain": 2.0,
                    "sensing_range": 3.0,
                    "passes": 6,
                }
                data = json.dumps(state).encode()
            new.writestr(item, data)
    return target


def test_a_run_is_evaluated_under_its_own_shield_unless_told(tiny_run) -> None:
    run = f"run={tiny_run.output_dir}"
    assert plan_evaluation([run]).env.world.shield.label == "drones"  # trained with the default
    assert plan_evaluation([run, "shield=full"]).env.world.shield.label == "full"
    tuned = plan_evaluation([run, "shield.margin=0.2"]).env.world.shield
    assert tuned.label == "drones" and tuned.margin == 0.2


def test_a_checkpoint_from_before_the_shield_group_evaluates_under_every_shield(tiny_run, tmp_path) -> None:
    old = _legacy_checkpoint(Path(tiny_run.output_dir), tmp_path / "ring-43b66e6.zip", avoidance=True)
    plan = plan_evaluation([f"run={old}"])
    assert plan.env.world.shield.label == "drones"  # what env.avoidance.enabled=true meant
    assert "avoidance" not in plan.config["env"]
    for shield in ("off", "drones", "full"):
        assert plan_evaluation([f"run={old}", f"shield={shield}"]).env.world.shield.label == shield
    folder = evaluate([f"run={old}", "shield=full", *SMALL, f"out={tmp_path / 'full'}"])
    assert all(r["shield"] == "full" for r in _rows(folder))
    paper = _legacy_checkpoint(Path(tiny_run.output_dir), tmp_path / "paper-43b66e6.zip", avoidance=False)
    assert plan_evaluation([f"run={paper}"]).env.world.shield.label == "off"
