"""A process's life around its run: stop signals held back where a run must not be cut in half, the memory
estimate a job is checked against before anything is built, and the logging of a run resumed without Hydra."""

from __future__ import annotations

import logging
import os
import signal

import pytest

from herdctl.config.hydra import compose, job_logging
from herdctl.env import env_config
from herdctl.env.memory import world_memory
from herdctl.errors import ConfigError
from herdctl.memory import GIB, MemoryEstimate, memory_limit, require_memory
from herdctl.tracking.signals import deferred_stops, stop_signals
from herdctl.train.plan import plan_training, training_memory


def test_a_stop_signal_inside_a_deferred_block_is_raised_at_its_end() -> None:
    reached = []
    with stop_signals(), pytest.raises(KeyboardInterrupt, match="SIGTERM"):
        with deferred_stops():
            os.kill(os.getpid(), signal.SIGTERM)
            with deferred_stops():  # nested: still held
                reached.append("inner")
            reached.append("outer")
        reached.append("never")
    assert reached == ["inner", "outer"]


def test_a_deferred_signal_does_not_replace_an_exception_already_raised() -> None:
    with stop_signals(), pytest.raises(ValueError, match="first"):
        with deferred_stops():
            os.kill(os.getpid(), signal.SIGINT)
            raise ValueError("first")
    with stop_signals():  # and nothing is left pending for the next block
        with deferred_stops():
            pass


def test_stop_signals_restore_the_previous_handlers() -> None:
    before = signal.getsignal(signal.SIGTERM)
    with stop_signals():
        assert signal.getsignal(signal.SIGTERM) is not before
    assert signal.getsignal(signal.SIGTERM) is before


def test_the_estimate_grows_with_the_herd_and_the_limit_is_a_config_key() -> None:
    small = world_memory(env_config(compose([])), 64, vec_env=True)
    big = world_memory(env_config(compose(["env.cattle.count=1000"])), 64, vec_env=True)
    assert big.total > 10 * (small.total - 0.6e9)
    plan = plan_training(compose(["env.cattle.count=100000"]))
    estimate = training_memory(plan)
    assert dict(estimate.parts)["rollout buffer"] > 100 * GIB  # 256 worlds x 12 slots x 600,000 values
    with pytest.raises(ConfigError, match=r"needs an estimated [\d.]+ GiB .*memory_limit_gb=64\)"):
        require_memory(estimate, "this run", {"memory_limit_gb": 64}, ["env.cattle.count"])
    require_memory(estimate, "this run", {"memory_limit_gb": estimate.total / GIB + 1}, [])
    assert memory_limit({"memory_limit_gb": 2})[0] == 2 * GIB
    with pytest.raises(ConfigError, match=r"memory_limit_gb=-1 is out of range"):
        memory_limit({"memory_limit_gb": -1})
    assert MemoryEstimate((("a", GIB), ("b", 3 * GIB))).describe(1) == "b 3 GiB"


def test_job_logging_appends_to_the_run_log_and_restores_the_root_logger(tmp_path) -> None:
    (tmp_path / "herdctl.log").write_text("first attempt\n")
    root = logging.getLogger()
    handlers = list(root.handlers)
    with job_logging(tmp_path):
        logging.getLogger("herdctl.train").info("second attempt")
    assert root.handlers == handlers
    lines = (tmp_path / "herdctl.log").read_text().splitlines()
    assert lines[0] == "first attempt" and lines[1].endswith("[herdctl.train][INFO] - second attempt")
