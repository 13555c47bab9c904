"""Scenario splits: dev, test and training ids never coincide, whatever the seeds, sharded or not."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from herdctl.config.hydra import compose
from herdctl.env import HerdingEnvCore
from herdctl.env.config import env_config
from herdctl.env.shards import split_worlds
from herdctl.errors import ConfigError
from herdctl.evaluate.command import evaluate
from herdctl.evaluate.plan import plan_evaluation
from herdctl.tracking import McapLogReader, RunFolder
from herdctl.world import HerdingWorld
from herdctl.world.scenario import SPLITS, SplitRange, _check_disjoint, split_ids, training_ids

EVAL = ["controller=cbf", "eval.drone_counts=[4]", "eval.episodes=2", "eval.episode_seconds=1"]


def test_the_splits_are_disjoint_id_ranges() -> None:
    ranges = sorted(SPLITS.values(), key=lambda r: r.start)
    assert [r.name for r in ranges] == ["dev", "test", "train"]
    for a, b in zip(ranges, ranges[1:], strict=False):
        assert a.stop <= b.start
    assert SPLITS["dev"].start == 0  # dev is the evaluation's scenarios before splits existed
    # The check that runs at import refuses ranges that overlap.
    with pytest.raises(AssertionError, match="dev and test overlap"):
        _check_disjoint({"dev": SplitRange("dev", 0, 10), "test": SplitRange("test", 5, 20)})


def test_split_ids_count_from_the_split_start_and_refuse_what_does_not_fit() -> None:
    np.testing.assert_array_equal(split_ids("dev", 3), [0, 1, 2])
    test = SPLITS["test"]
    np.testing.assert_array_equal(split_ids("test", 2, first=5), [test.start + 5, test.start + 6])
    with pytest.raises(ConfigError, match="out of range: allowed at most 1,000,000"):
        split_ids("test", 3, first=test.size - 2)
    with pytest.raises(ConfigError, match="split='val' is unknown"):
        split_ids("val", 1)


@settings(max_examples=200, deadline=None)
@given(
    worlds=st.integers(1, 4096),
    episodes=st.integers(0, 10**9),
    world=st.integers(0, 4095),
)
def test_no_training_episode_is_an_evaluation_scenario(worlds: int, episodes: int, world: int) -> None:
    sid = int(training_ids(np.array([episodes]), np.array([world % worlds]), worlds)[0])
    assert sid in SPLITS["train"]
    assert sid not in SPLITS["dev"] and sid not in SPLITS["test"]


def _played_ids(core: HerdingEnvCore, resets: int) -> list[np.ndarray]:
    out = []
    for _ in range(resets):
        core.reset()
        out.append(core.world.scenario_id.copy())
    return out


def test_sharded_cores_play_the_training_ids_of_the_unsharded_one() -> None:
    config = env_config(compose(["drones.max=6"]))
    total = 7
    plain = _played_ids(HerdingEnvCore(config, total, seed=1000), 3)
    for shards in (2, 3):
        pieces = []
        for first, count in split_worlds(total, shards):
            core = HerdingEnvCore(config, count, seed=1000, world_offset=first, total_worlds=total)
            pieces.append(_played_ids(core, 3))
        for e in range(3):
            np.testing.assert_array_equal(np.concatenate([p[e] for p in pieces]), plain[e])
    ids = np.concatenate(plain)
    assert len(set(ids.tolist())) == ids.size  # every episode its own scenario
    assert all(int(i) in SPLITS["train"] for i in ids)
    # Even with the evaluation's seed, training never meets the dev herds.
    dev = HerdingWorld(config.world, 1, seed=1000)
    dev.reset(scenario_ids=split_ids("dev", 1))
    train = HerdingWorld(config.world, 1, seed=1000)
    train.reset()
    assert not np.array_equal(dev.cattle_pos, train.cattle_pos)


def test_eval_split_is_validated() -> None:
    with pytest.raises(ConfigError, match=r"eval.split='holdout' is unknown: allowed dev, test"):
        plan_evaluation([*EVAL, "eval.split=holdout"])
    with pytest.raises(ConfigError, match=r"eval.episodes=1000001 is out of range: allowed <= 1,000,000"):
        plan_evaluation([*EVAL, "eval.episodes=1000001", "eval.split=test"])


def test_the_test_split_plays_its_own_scenarios_and_says_so(tmp_path: Path) -> None:
    test_folder = evaluate([*EVAL, "eval.split=test", "eval.trajectory_episodes=1", f"out={tmp_path / 't'}"])
    dev_folder = evaluate([*EVAL, f"out={tmp_path / 'd'}"])
    summary = json.loads((test_folder / "summary.json").read_text())
    assert summary["split"] == "test" and summary["seed"] == 1000 and summary["cattle"] == "still"
    assert json.loads((dev_folder / "summary.json").read_text())["split"] == "dev"
    assert RunFolder.open(test_folder).manifest.extra["split"] == "test"
    with open(test_folder / "episodes.csv") as fh:
        episodes = sorted(int(r["episode"]) for r in csv.DictReader(fh))
    assert episodes == [SPLITS["test"].start, SPLITS["test"].start + 1]
    scenes = [t for t in McapLogReader(test_folder / "logs" / "eval.mcap").topic_counts() if "/scenes/" in t]
    assert scenes == [f"/eval/scenes/cbf/4/{SPLITS['test'].start}"]  # the split's first episode
