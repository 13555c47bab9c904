"""The curriculum: the paper's 7 levels, success tests, promotion rule and its checkpointed state."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml

from herdctl.errors import ConfigError
from herdctl.train.curriculum import (
    PromotionConfig,
    PromotionTracker,
    SuccessConfig,
    curriculum_config,
    episode_success,
)

PAPER = Path(__file__).resolve().parent.parent / "conf" / "curriculum" / "paper.yaml"


def paper() -> dict:
    return yaml.safe_load(PAPER.read_text())


def test_paper_curriculum_has_seven_levels_in_three_phases() -> None:
    c = curriculum_config(paper())
    assert [level.phase for level in c.levels] == ["formation"] * 3 + ["approach"] * 2 + ["herding"] * 2
    tolerances = [
        float(o.split("=")[1])
        for level in c.levels[:3]
        for o in level.overrides
        if o.startswith("termination.success_spacing_tolerance=")
    ]
    assert tolerances == sorted(tolerances, reverse=True) and len(set(tolerances)) == 3  # tightening
    assert c.checkpoint_name(0) == "level-1-formation-1.zip"
    assert c.levels[0].overrides[:2] == ("drones.min=4", "drones.max=4")  # 4 drones only, early on
    assert "drones.max=12" in c.levels[-1].overrides
    assert c.reward_presets == ("paper", "authors")


@pytest.mark.parametrize(
    ("patch", "message"),
    [
        ({"start_level": 7}, r"curriculum.start_level=7 is out of range: allowed a level index in \[0, 6\]"),
        ({"levels": []}, r"curriculum.levels is empty"),
        ({"stop_level": 7}, r"stop_level=7 is out of range: allowed null or a level index in \[start_l"),
        ({"start_level": 3, "stop_level": 2}, r"stop_level=2 is out of range: allowed .*start_level=3"),
    ],
)
def test_bad_curricula_are_named(patch: dict, message: str) -> None:
    data = paper() | patch
    with pytest.raises(ConfigError, match=message):
        curriculum_config(data)


def test_bad_level_fields_are_named() -> None:
    data = paper()
    data["levels"][2]["phase"] = "grazing"
    with pytest.raises(ConfigError, match=r"levels\[2\].phase='grazing' is unknown: allowed formation"):
        curriculum_config(data)
    data = paper()
    data["levels"][0]["promotion"]["success_rate"] = 1.5
    with pytest.raises(ConfigError, match=r"levels\[0\].promotion.success_rate=1.5"):
        curriculum_config(data)
    data = paper()
    data["levels"][1]["overrides"] = ["drones.max"]
    with pytest.raises(ConfigError, match=r"'drones.max' is not of the form key=value"):
        curriculum_config(data)


def square(side: float) -> np.ndarray:
    return np.array([[0.0, 0.0], [side, 0.0], [side, side], [0.0, side]])


def test_spacing_success_needs_every_drone_near_d_star() -> None:
    drones = np.stack([square(0.8), square(0.8) * np.array([1.0, 1.6])])  # second: y spacing 1.28
    cows = np.zeros((2, 1, 2)) + 50.0
    mask = np.ones((2, 4), dtype=bool)
    ok = episode_success(SuccessConfig(spacing_tolerance=0.2), np.zeros(2, bool), drones, cows, mask, 0.8)
    assert ok.tolist() == [True, True]  # nearest neighbour along x is still 0.8 in both
    drones[1, 1] = [3.0, 0.0]  # one drone strays: its nearest is far
    ok = episode_success(SuccessConfig(spacing_tolerance=0.2), np.zeros(2, bool), drones, cows, mask, 0.8)
    assert ok.tolist() == [True, False]


def test_failures_effectiveness_and_approach() -> None:
    drones = np.stack([square(4.0), square(4.0)])
    cows = np.stack([np.array([[2.0, 2.0], [1.0, 1.0]]), np.array([[2.0, 2.0], [9.0, 9.0]])])
    mask = np.ones((2, 4), dtype=bool)
    failed = np.array([False, False])
    assert episode_success(SuccessConfig(min_effectiveness=60), failed, drones, cows, mask, 0.8).tolist() == [
        True,
        False,
    ]
    assert episode_success(SuccessConfig(), np.array([True, False]), drones, cows, mask, 0.8).tolist() == [
        False,
        True,
    ]
    # Approach: every drone's nearest cow within 0.5 m of a 1.41 m standoff.
    near = SuccessConfig(approach_tolerance=0.5, standoff=np.hypot(1.0, 1.0))
    assert episode_success(near, failed, drones, cows, mask, 0.8).tolist() == [False, False]
    ring = np.stack([np.array([[1.0, 2.0], [3.0, 2.0], [2.0, 1.0], [2.0, 3.0]])] * 2)
    assert episode_success(
        SuccessConfig(approach_tolerance=0.1, standoff=1.0), failed, ring, cows[:1].repeat(2, 0), mask, 0.8
    ).tolist() == [True, True]


def test_inactive_drones_are_ignored_by_success_tests() -> None:
    drones = np.concatenate([square(0.8), [[30.0, 30.0]]])[None]
    mask = np.array([[True, True, True, True, False]])
    ok = episode_success(SuccessConfig(spacing_tolerance=0.1), np.zeros(1, bool), drones, drones, mask, 0.8)
    assert ok.tolist() == [True]


def test_promotion_needs_a_full_window_at_rate_with_enough_successes() -> None:
    tracker = PromotionTracker(
        PromotionConfig(window=10, success_rate=0.8, min_successes=12, max_timesteps=10**9)
    )
    tracker.record(np.ones(9, dtype=bool))
    assert not tracker.mastered  # window not full
    tracker.record(np.array([True]))
    assert tracker.success_rate == 1.0 and not tracker.mastered  # 10 successes < 12
    tracker.record(np.array([False, False, False]))
    assert tracker.success_rate == pytest.approx(0.7) and not tracker.mastered
    tracker.record(np.ones(7, dtype=bool))
    assert tracker.success_rate == pytest.approx(0.7) and not tracker.mastered  # 3 failures still in window
    tracker.record(np.array([True]))
    assert tracker.success_rate == pytest.approx(0.8) and tracker.mastered and tracker.done


def test_budget_cap_and_state_round_trip() -> None:
    rule = PromotionConfig(window=5, success_rate=1.0, min_successes=0, max_timesteps=1000)
    tracker = PromotionTracker(rule)
    tracker.add_steps(600)
    tracker.record(np.array([True, False]))
    assert not tracker.done
    restored = PromotionTracker(rule)
    restored.load_state(tracker.state())
    assert restored.state() == tracker.state()
    restored.add_steps(400)
    assert restored.budget_spent and restored.done and not restored.mastered


def test_a_level_whose_budget_ends_before_one_episode_per_world_is_named() -> None:
    """The default's formation-1 (3 M agent-steps) is shorter than one 30 s episode at 60 Hz for each of its
    256 worlds at 8 drones on average (256 x 8 x 1800 = 3,686,400), and a scaled budget cuts every level below
    its episode; fewer worlds make the same budget long enough."""
    from herdctl.config.hydra import compose
    from herdctl.train.plan import plan_training, short_levels, whole_episode_steps

    default = plan_training(compose([]))
    assert whole_episode_steps(default, 0) == 256 * 8 * 1800
    assert whole_episode_steps(default, 5) == 256 * 8 * 4800  # herding-1: 80 s
    assert short_levels(default) == [(0, 3_000_000, 3_686_400)]
    scaled = plan_training(compose(["curriculum.budget_scale=0.109"]))
    assert [k for k, _, _ in short_levels(scaled)] == list(range(7))
    assert short_levels(plan_training(compose(["algo.n_worlds=64"]))) == []
    later = plan_training(compose(["curriculum.start_level=1", "curriculum.budget_scale=0.109"]))
    assert [k for k, _, _ in short_levels(later)] == list(range(1, 7))  # only the levels it trains


def test_the_run_log_warns_of_a_level_too_short_for_its_episodes(tiny_run) -> None:
    """The tiny run's formation-1 (3 M x 0.0003 agent-steps) is below one 3 s episode at 60 Hz for each of its
    2 worlds (2 x 8 x 180 = 2,880 agent-steps); its herding-1 (8 s episodes) is not."""
    import re

    text = (Path(tiny_run.output_dir) / "herdctl.log").read_text()
    warned = re.findall(
        r"level ([\w-]+): its budget, ([\d,]+) agent-steps, is less than one episode for each of "
        r"the 2 worlds \(([\d,]+) agent-steps",
        text,
    )
    assert ("formation-1", "899", "2,880") in warned
    assert "herding-1" not in {name for name, _, _ in warned}  # 9,000 agent-steps against 7,680
