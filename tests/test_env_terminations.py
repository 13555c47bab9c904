"""Episode ends by name: each termination fires on its condition, the time limit truncates."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from herdctl.config.schema import DronesConfig, WorldConfig
from herdctl.env import ENDINGS, HerdingEnvConfig, HerdingEnvCore, TaskConfig, TerminationConfig
from herdctl.env.terminations import failure_conditions

SLOTS = 5


def _core(termination: TerminationConfig | None = None) -> HerdingEnvCore:
    drones = DronesConfig(min=3, max=SLOTS)
    task = TaskConfig(drones=drones, termination=termination or TerminationConfig())
    return HerdingEnvCore(HerdingEnvConfig(world=WorldConfig(drones=drones), task=task), 1, seed=0)


def _place(core: HerdingEnvCore, drones, herd_centre=(5.0, 5.0)) -> None:
    xy = np.zeros((1, SLOTS, 2))
    xy[0, : len(drones)] = drones
    mask = np.zeros((1, SLOTS), bool)
    mask[0, : len(drones)] = True
    cows = (
        np.stack(np.meshgrid(np.arange(4.0), np.arange(4.0)), -1).reshape(1, 16, 2)
        + np.array(herd_centre)
        - 1.5
    )
    core.reset_scene(xy, mask, cows)


def _step(core: HerdingEnvCore):
    return core.step(np.zeros((1, SLOTS, 2)))


SAFE = [(0.0, 0.0), (1.0, 0.0), (0.0, 1.0), (1.0, 1.0)]


def test_safe_scene_ends_nothing():
    core = _core()
    _place(core, SAFE)
    result = _step(core)
    assert set(result.endings) == set(ENDINGS)
    assert not any(v[0] for v in result.endings.values())
    assert not result.terminated[0] and not result.truncated[0]
    assert (result.terms["failure"] == 0).all() and (result.terms["terminal_herding"] == 0).all()


@pytest.mark.parametrize(
    "name, drones, herd",
    [
        ("collision", [(0.0, 0.0), (0.15, 0.0), (0.0, 1.0), (1.0, 1.0)], (5.0, 5.0)),
        ("isolation", [(0.0, 0.0), (1.0, 0.0), (0.0, 1.0), (9.5, 0.0)], (5.0, 5.0)),
        ("centroid_distance", SAFE, (20.0, 0.0)),
    ],
)
def test_each_termination_fires_by_name(name, drones, herd):
    core = _core()
    _place(core, drones, herd)
    result = _step(core)
    fired = [k for k, v in result.endings.items() if v[0]]
    assert fired == [name]
    assert result.terminated[0] and not result.truncated[0]
    # A failure: the failure term is -1 for the drones that fly, no terminal bonus.
    np.testing.assert_array_equal(result.terms["failure"][0], [-1, -1, -1, -1, 0])
    assert (result.terms["terminal_centroid"] == 0).all()


def test_thresholds_are_configurable():
    core = _core(TerminationConfig(collision_distance=0.1, isolation_distance=10.0, centroid_distance=30.0))
    _place(core, [(0.0, 0.0), (0.15, 0.0), (0.0, 1.0), (9.5, 0.0)], (20.0, 0.0))
    assert not _step(core).terminated[0]


def test_altitude_failure():
    mask = np.ones((2, 3), bool)
    altitude = np.array([[0.45, 0.5, 0.45], [0.45, 0.1, 0.45]])
    ends = failure_conditions(np.ones((2, 3)), mask, np.zeros(2), altitude, 0.45, TerminationConfig())
    assert ends["altitude"].tolist() == [False, True]
    mask[1, 1] = False  # a padded slot cannot fail
    ends = failure_conditions(np.ones((2, 3)), mask, np.zeros(2), altitude, 0.45, TerminationConfig())
    assert not ends["altitude"].any()


def test_time_limit_truncates_and_pays_the_terminal_bonus():
    core = _core(TerminationConfig(episode_seconds=5 / 60))
    assert core.max_steps == 5
    _place(core, SAFE)
    for _ in range(4):
        assert not _step(core).truncated[0]
    result = _step(core)
    assert result.truncated[0] and not result.terminated[0]
    assert result.endings["time_limit"][0]
    distance = result.centroid_distance[0]
    np.testing.assert_allclose(result.terms["terminal_centroid"][0, :4], -1.5 * distance)
    np.testing.assert_allclose(result.terms["terminal_herding"][0, :4], -5.0)  # no cow enclosed
    assert result.terms["terminal_centroid"][0, 4] == 0  # padded slot


def test_success_terminates_with_the_bonus():
    core = _core(TerminationConfig(success_centroid_distance=1.0, success_effectiveness=50.0))
    # A square of drones around the herd: every cow enclosed, centroids together.
    _place(core, [(-1.0, -1.0), (3.0, -1.0), (3.0, 3.0), (-1.0, 3.0)], herd_centre=(1.0, 1.0))
    result = _step(core)
    assert result.endings["success"][0] and result.terminated[0] and not result.truncated[0]
    np.testing.assert_allclose(result.terms["terminal_centroid"][0, :4], 5.0)
    np.testing.assert_allclose(result.terms["terminal_herding"][0, :4], 10.0)


def test_set_task_changes_episode_length_and_drone_counts():
    core = _core()
    task = core.task
    core.set_task(
        dataclasses.replace(
            task,
            termination=dataclasses.replace(task.termination, episode_seconds=2 / 60),
            drones=DronesConfig(min=3, max=3),
        )
    )
    core.reset()
    assert core.active_mask.sum() == 3
    _step(core)
    assert _step(core).truncated[0]
    with pytest.raises(Exception, match="drones.max"):
        core.set_task(dataclasses.replace(task, drones=DronesConfig(min=4, max=12)))
