"""The SB3 logger output: every dump becomes one metrics message in the MCAP log."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch
from stable_baselines3.common.logger import Logger

from herdctl.tracking import McapLogReader, McapLogWriter
from herdctl.tracking.sb3 import McapKVWriter


def test_logger_dumps_become_metrics_messages(tmp_path: Path) -> None:
    path = tmp_path / "train.mcap"
    with McapLogWriter(path) as log:
        logger = Logger(folder=None, output_formats=[McapKVWriter(log)])
        logger.record("train/value_loss", np.float32(0.5))
        logger.record("train/std", torch.tensor(1.25))
        logger.record("rollout/ep_rew_mean", 3.0)
        logger.record("time/fps", 1234)
        logger.record("eval/success rate", 0.75)  # a name Foxglove cannot address is sanitised
        logger.record("train/hidden", 9.0, exclude="mcap")
        logger.record("train/note", "text is skipped")
        logger.record("train/weights", np.ones(3))  # not a scalar: skipped
        logger.dump(step=2048)
        logger.record("time/fps", 1300)
        logger.dump(step=4096)
        logger.close()  # leaves the MCAP writer to its owner
        assert not log.closed

    got = McapLogReader(path).read("/train/sb3")
    assert [m.data for m in got] == [
        {
            "step": 2048,
            "train": {"value_loss": 0.5, "std": 1.25},
            "rollout": {"ep_rew_mean": 3.0},
            "time": {"fps": 1234},
            "eval": {"success_rate": 0.75},
        },
        {"step": 4096, "time": {"fps": 1300}},
    ]
    assert got[0].log_time_ns <= got[1].log_time_ns


def test_sb3_formats_get_every_metric_at_the_given_step(tmp_path: Path) -> None:
    """TensorBoard and CSV, read back with tensorboard's own reader and the csv module."""
    import csv

    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    from herdctl.tracking.sb3 import SB3Outputs

    with SB3Outputs(["mcap", "tensorboard", "csv"], tmp_path, suffix="-2") as out:
        first = {"success_rate": 0.5, "reward/centroid": 0.25, "level_name": "x", "eta_s": None}
        out.write("train", first, 100)
        out.write("train", {"success_rate": 0.75, "reward/centroid": 0.5, "loss/value_loss": 2.0}, 250)
        point = {"effectiveness": 40.0, "drones_8/collisions": 1, "shield": "drones", "more": {"a": 2}}
        out.write("eval", point, 250, keep_namespaces=False)
    acc = EventAccumulator(str(tmp_path / "tensorboard"))
    acc.Reload()
    tags = set(acc.Tags()["scalars"])
    assert {"train/success_rate", "reward/centroid", "loss/value_loss", "eval/effectiveness"} <= tags
    assert {"eval/drones_8/collisions", "eval/more/a"} <= tags
    assert not any("level_name" in t or "shield" in t for t in tags)  # strings are not scalars
    assert [(e.step, e.value) for e in acc.Scalars("train/success_rate")] == [(100, 0.5), (250, 0.75)]
    with open(tmp_path / "train-2.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert [float(r["reward/centroid"]) for r in rows] == [0.25, 0.5]
    assert rows[0]["loss/value_loss"] == "" and float(rows[1]["loss/value_loss"]) == 2.0
    with open(tmp_path / "eval-2.csv", newline="") as fh:
        (row,) = list(csv.DictReader(fh))
    assert float(row["eval/effectiveness"]) == 40.0
    # mcap alone writes nothing here (the MCAP log is written elsewhere); a misspelled format is refused.
    SB3Outputs(["mcap"], tmp_path / "none").write("train", {"a": 1}, 1)
    assert not (tmp_path / "none").exists()
    with pytest.raises(ValueError, match="'tensorbord' is unknown: allowed mcap, tensorboard, csv, stdout"):
        SB3Outputs(["tensorbord"], tmp_path)


def test_with_agent_steps_the_mcap_writer_counts_no_padded_slots(tmp_path: Path) -> None:
    path = tmp_path / "train.mcap"
    with McapLogWriter(path) as log:
        logger = Logger(folder=None, output_formats=[McapKVWriter(log, agent_steps=lambda: 777)])
        logger.record("train/value_loss", 0.5)
        logger.record("time/fps", 1234)
        logger.record("time/total_timesteps", 4096)
        logger.dump(step=4096)
    (got,) = McapLogReader(path).read("/train/sb3")
    assert got.data == {"agent_steps": 777, "train": {"value_loss": 0.5}}
