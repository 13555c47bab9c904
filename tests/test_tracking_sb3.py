"""The SB3 logger output: every dump becomes one metrics message in the MCAP log."""

from __future__ import annotations

from pathlib import Path

import numpy as np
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
