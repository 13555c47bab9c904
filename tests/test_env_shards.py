"""Worlds stepped in shards, in worker processes: the same episodes bit for bit, and clean failure."""

from __future__ import annotations

import dataclasses
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from herdctl.config.hydra import compose
from herdctl.env.config import env_config
from herdctl.env.shards import EnvWorkerError, split_worlds
from herdctl.env.vec_env import HerdingVecEnv
from herdctl.world.scenario import SPLITS

# Collisions (no safety shield, random actions) end episodes at different times in different worlds,
# and a 2 s limit ends the rest: every merge path gets exercised.
OVERRIDES = ["shield=off", "drones.min=4", "drones.max=8", "termination.episode_seconds=2"]


def _env(
    processes: int, n_worlds: int = 7, local_share: float | None = None, extra: tuple[str, ...] = ()
) -> HerdingVecEnv:
    config = env_config(compose([*OVERRIDES, *extra]))
    return HerdingVecEnv(
        config, n_worlds, seed=1, global_state_in_obs=True, processes=processes, local_share=local_share
    )


@pytest.fixture
def make_env():
    """``make_env(processes, ...)``: a test env (:func:`_env`), closed with its workers after the test."""
    made: list[HerdingVecEnv] = []

    def make(*args, **kwargs) -> HerdingVecEnv:
        made.append(_env(*args, **kwargs))
        return made[-1]

    yield make
    for env in made:
        env.close()


def _same_step(a: tuple, b: tuple) -> None:
    for x, y in zip(a[:3], b[:3], strict=True):
        np.testing.assert_array_equal(x, y)
    for info_a, info_b in zip(a[3], b[3], strict=True):
        assert info_a.keys() == info_b.keys()
        for key in info_a:
            np.testing.assert_array_equal(info_a[key], info_b[key])


@pytest.mark.parametrize(
    ("n_worlds", "shards", "share"), [(7, 2, None), (7, 3, None), (128, 2, 0.33), (5, 9, None)]
)
def test_split_worlds_is_contiguous_and_covers_every_world_once(n_worlds, shards, share) -> None:
    spans = split_worlds(n_worlds, shards, share)
    assert len(spans) == min(shards, n_worlds)
    assert spans[0][0] == 0 and all(count >= 1 for _, count in spans)
    assert all(a + n == b for (a, n), (b, _) in zip(spans, spans[1:], strict=False))
    assert spans[-1][0] + spans[-1][1] == n_worlds
    rest = [count for _, count in spans[1:]]
    assert max(rest) - min(rest) <= 1
    if share is not None:
        assert spans[0][1] == round(share * n_worlds)


def test_split_worlds_refuses_a_share_outside_zero_one() -> None:
    with pytest.raises(ValueError, match="first_share=1.0 must be in"):
        split_worlds(8, 2, 1.0)


# A herd with every random term on (drifting consensus point, grazing noise, laggards drawn per scenario):
# its randomness follows each world's scenario, so sharding must not change it either.
RANDOM_HERD = ("env/cattle=moving", "env.cattle.laggards.fraction=0.25", "env.cattle.panic.enabled=true")


@pytest.mark.parametrize(
    ("processes", "share", "extra"), [(2, None, ()), (3, None, ()), (2, 0.2, ()), (3, None, RANDOM_HERD)]
)
def test_sharded_env_plays_the_same_episodes_bit_for_bit(
    make_env, processes: int, share: float | None, extra: tuple[str, ...]
) -> None:
    plain, sharded = make_env(1, extra=extra), make_env(processes, local_share=share, extra=extra)
    assert sharded.processes == processes
    np.testing.assert_array_equal(plain.reset(), sharded.reset())
    # Action stream 3: among the training split's scenarios it collides one world at step 78 (stream 0 did
    # so among the scenario ids training used before the splits, 0 ..).
    rng = np.random.default_rng(3)
    partial_ends = 0
    for step in range(240):
        if step == 120:  # a curriculum switch reaches every shard
            task = plain.task
            new = dataclasses.replace(
                task, termination=dataclasses.replace(task.termination, episode_seconds=1.0)
            )
            plain.set_task(new)
            sharded.set_task(new)
        actions = rng.uniform(-1, 1, (plain.num_envs, 2)).astype(np.float32)
        _same_step(plain.step(actions), sharded.step(actions))
        assert plain.reward_terms.keys() == sharded.reward_terms.keys()
        for name, term in plain.reward_terms.items():
            np.testing.assert_array_equal(term, sharded.reward_terms[name])
        for name, ended in plain.last_endings.items():
            np.testing.assert_array_equal(ended, sharded.last_endings[name])
        a, b = plain.last_terminal, sharded.last_terminal
        assert (a is None) == (b is None)
        if a is not None:
            assert a.reasons == b.reasons
            for field in a._fields:
                np.testing.assert_array_equal(getattr(a, field), getattr(b, field))
            partial_ends += a.worlds.size < plain.n_worlds
    assert partial_ends > 0, "no step ended only some worlds' episodes: the test lost its coverage"
    np.testing.assert_array_equal(plain.episodes_started, sharded.episodes_started)
    np.testing.assert_array_equal(plain.active_mask, sharded.active_mask)
    np.testing.assert_array_equal(plain.world_global_state(), sharded.world_global_state())
    for world in (0, plain.n_worlds - 1):
        for x, y in zip(plain.frame(world), sharded.frame(world), strict=True):
            np.testing.assert_array_equal(x, y)


def test_episode_counters_are_counted_here_as_the_shards_count_them(make_env) -> None:
    env = make_env(2)
    env.reset()
    rng = np.random.default_rng(3)
    for _ in range(200):
        env.step(rng.uniform(-1, 1, (env.num_envs, 2)).astype(np.float32))
    truth = np.concatenate([env._local.episodes_started(), env._shards[1].call("episodes_started")])
    np.testing.assert_array_equal(env.episodes_started, truth)
    assert truth.max() > 1


def test_restored_episode_counters_continue_the_scenario_sequence_in_every_shard(make_env) -> None:
    plain, sharded = make_env(1), make_env(2)
    counts = np.arange(plain.n_worlds) + 5
    for env in (plain, sharded):
        env.set_episodes_started(counts)
    np.testing.assert_array_equal(sharded.episodes_started, counts)
    plain.reset()
    sharded.reset()
    train = SPLITS["train"].start  # training plays the train split's ids (herdctl.world.scenario)
    np.testing.assert_array_equal(plain.core.world.scenario_id, train + counts * 7 + np.arange(7))
    np.testing.assert_array_equal(plain.world_global_state(), sharded.world_global_state())


def test_a_sharded_env_has_no_single_core(make_env) -> None:
    env = make_env(2)
    with pytest.raises(AttributeError, match="steps its worlds in 2 processes"):
        _ = env.core


def test_a_dead_worker_is_a_clear_error_and_close_still_works(make_env) -> None:
    env = make_env(2)
    env.reset()
    worker = env._shards[1]
    os.kill(worker.process.pid, signal.SIGKILL)
    worker.process.join(timeout=10)
    with pytest.raises(EnvWorkerError, match=r"worker for worlds 4-6 .* died .*algo.env_processes=1"):
        env.step(np.zeros((env.num_envs, 2), dtype=np.float32))
    env.close()
    env.close()  # twice is fine
    assert not worker.process.is_alive()


def test_close_ends_the_workers(make_env) -> None:
    env = make_env(3)
    workers = [shard.process for shard in env._shards[1:]]
    assert all(p.is_alive() for p in workers)
    env.close()
    assert not any(p.is_alive() for p in workers)
    assert all(p.exitcode == 0 for p in workers)


def test_a_failing_call_in_a_worker_names_it_and_keeps_the_pipe_in_step(make_env) -> None:
    env = make_env(2)
    env.reset()
    with pytest.raises(EnvWorkerError, match=r"worlds 4-6 failed: .*ValueError"):
        env._shards[1].call("step", np.full((3, 8, 2), np.nan))
    # The next calls get their own answers.
    np.testing.assert_array_equal(env.episodes_started, np.ones(7))
    assert env.world_global_state().shape == (7, env.state_space.shape[0])


def test_a_call_while_a_step_is_in_flight_is_refused_and_the_step_still_lands(make_env) -> None:
    plain, env = make_env(1), make_env(2)
    plain.reset()
    env.reset()
    actions = np.random.default_rng(0).uniform(-1, 1, (env.num_envs, 2)).astype(np.float32)
    env.step_async(actions)
    with pytest.raises(
        EnvWorkerError, match=r"global_state\(\) sent while the answer to step\(\) is still due"
    ):
        env.world_global_state()
    _same_step(plain.step(actions), env.step_wait())


def test_bad_actions_are_refused_before_any_shard_steps(make_env) -> None:
    plain, env = make_env(1), make_env(2)
    plain.reset()
    env.reset()
    bad = np.zeros((env.num_envs, 2), dtype=np.float32)
    bad[-1, 0] = np.nan  # a slot of the worker's worlds
    with pytest.raises(ValueError, match="finite values in"):
        env.step(bad)
    with pytest.raises(ValueError, match=r"expected \(56, 2\)"):
        env.step(np.zeros((3, 2), dtype=np.float32))
    actions = np.random.default_rng(1).uniform(-1, 1, (env.num_envs, 2)).astype(np.float32)
    _same_step(plain.step(actions), env.step(actions))  # nothing stepped: still in step


def test_a_step_that_fails_part_way_leaves_the_env_refusing_further_steps(make_env, monkeypatch) -> None:
    env = make_env(2)
    env.reset()

    def fail(actions):
        raise RuntimeError("shard 0 broke")

    monkeypatch.setattr(env._local, "step", fail)
    zeros = np.zeros((env.num_envs, 2), dtype=np.float32)
    with pytest.raises(RuntimeError, match="shard 0 broke"):
        env.step(zeros)
    with pytest.raises(RuntimeError, match="out of step"):
        env.step(zeros)


def test_restored_counters_survive_a_pending_seed(make_env) -> None:
    """SB3 seeds the env when it builds a model, before a resume restores the counters; the reset that
    applies the seed must not zero them again."""
    env = make_env(2)
    env.seed(1)
    counts = np.arange(7) + 5
    env.set_episodes_started(counts)
    env.reset()
    np.testing.assert_array_equal(env.episodes_started, counts + 1)
    truth = np.concatenate([env._local.episodes_started(), env._shards[1].call("episodes_started")])
    np.testing.assert_array_equal(truth, counts + 1)


def test_an_env_nobody_closed_does_not_hold_up_the_exit(tmp_path) -> None:
    script = (
        "from herdctl.config.hydra import compose\n"
        "from herdctl.env.config import env_config\n"
        "from herdctl.env.vec_env import HerdingVecEnv\n"
        "env = HerdingVecEnv(env_config(compose([])), 4, processes=2)\n"
        "env.reset()\n"
        "print(env._shards[1].process.pid, flush=True)\n"
    )
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    worker = int(done.stdout.split()[0])
    deadline = time.monotonic() + 10
    while time.monotonic() < deadline and _alive(worker):
        time.sleep(0.05)
    assert not _alive(worker)


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    return True


def test_workers_outlast_a_group_wide_sigterm_until_the_parent_closes_them(make_env) -> None:
    """Slurm and `timeout` signal every process of the job: the worker must still answer the parent, which
    checkpoints before it stops."""
    env = make_env(2)
    env.reset()
    os.kill(env._shards[1].process.pid, signal.SIGTERM)
    os.kill(env._shards[1].process.pid, signal.SIGINT)
    env.step(np.zeros((env.num_envs, 2), dtype=np.float32))
    assert env._shards[1].process.is_alive()


@pytest.mark.parametrize("processes", [1, 2])
def test_an_ended_episode_reports_how_long_it_ran(make_env, processes: int) -> None:
    """``TerminalSnapshot.seconds``: the steps each world played since its reset, times the control period; a
    time-limit ending ran the whole 2 s, a collision less (what training's ``episode_seconds`` averages)."""
    env = make_env(processes)
    env.reset()
    dt = env.config.world.env.dt
    played = np.zeros(env.n_worlds, dtype=int)
    rng = np.random.default_rng(3)
    seen: dict[str, list[float]] = {}
    for _ in range(300):
        env.step(rng.uniform(-1, 1, (env.num_envs, 2)).astype(np.float32))
        played += 1
        ended = env.last_terminal
        if ended is None:
            continue
        np.testing.assert_allclose(ended.seconds, played[ended.worlds] * dt)
        for reason, seconds in zip(ended.reasons, ended.seconds, strict=True):
            seen.setdefault(reason, []).append(float(seconds))
        played[ended.worlds] = 0
    assert seen["time_limit"] and np.allclose(seen["time_limit"], 2.0)
    assert seen["collision"] and max(seen["collision"]) < 2.0
