"""``obs.critic_clocks`` (a herdctl departure, issue 13): the spacing success test's hold progress in the
critic's global state, off by default and in the paper preset, the actors' observation untouched."""

from __future__ import annotations

import csv
import dataclasses
from pathlib import Path

import numpy as np
import pytest
import torch as th
from conftest import TINY_TRAIN

from herdctl.config.defaults import preset_config
from herdctl.config.hydra import compose
from herdctl.config.schema import DronesConfig, ShieldConfig, WorldConfig
from herdctl.env import HerdingEnvCore, ObservationConfig
from herdctl.env.config import HerdingEnvConfig, TaskConfig, TerminationConfig, env_config, paper_reward
from herdctl.env.layout import state_layout
from herdctl.env.memory import slot_size
from herdctl.env.terminations import hold_progress
from herdctl.errors import ConfigError
from herdctl.evaluate.command import evaluate
from herdctl.tracking.checkpoint import CheckpointError, load_zip, read_state
from herdctl.train.launch import train_from_args
from herdctl.train.plan import plan_training

OBS = preset_config(ObservationConfig, "obs", "obs/default")
CLOCKS = dataclasses.replace(OBS, critic_clocks=True)
# Level 1 of the paper preset with a short hold: the closest two drones strictly inside 0.8 m +- 30 %.
HOLD = 1.5  # [s]
TERM = TerminationConfig(
    success_spacing_tolerance=0.3, success_spacing_hold=HOLD, success_strict=True, episode_seconds=20.0
)
# The global state before obs.critic_clocks existed (herdctl/env/layout.py at 3c9fbd0).
PLAIN_STATE = (
    "drone_xy",
    "drone_velocity",
    "drone_active",
    "cattle_xy",
    "cattle_velocity",
    "drone_centroid",
    "time_left",
)


def core_for(obs: ObservationConfig, termination: TerminationConfig = TERM) -> HerdingEnvCore:
    """One world of 4 kinematic drones, no shield, the paper's reward, a still herd 10 m away."""
    off = preset_config(ShieldConfig, "shield", "shield/off")
    world = WorldConfig(drones=DronesConfig(min=4, max=4), shield=off)
    task = TaskConfig(reward=paper_reward(), termination=termination, drones=world.drones)
    core = HerdingEnvCore(HerdingEnvConfig(world=world, obs=obs, task=task), 1, seed=0)
    drones = np.array([[0.0, 0.0], [0.8, 0.0], [0.8, 0.8], [0.0, 0.8]])  # closest pair 0.8 m = d*
    g = (np.arange(4) - 1.5) * 0.9
    cows = np.stack(np.meshgrid(g, g), -1).reshape(-1, 2) + [10.0, 0.0]
    core.reset_scene(drones[None], np.ones((1, 4), dtype=bool), cows[None])
    return core


def closest_pair(core: HerdingEnvCore) -> float:
    p = core.world.drone_pos[0]
    d = np.linalg.norm(p[:, None] - p[None], axis=-1)
    return float(d[~np.eye(len(p), dtype=bool)].min())


def action_for(step: int, core: HerdingEnvCore, returned: list[bool]) -> np.ndarray:
    """Still for 20 steps (the hold rises), drone 1 towards drone 0 for 22 (out of the band below 0.56 m),
    back until it is 0.68 m from drone 0 again (in the band; ``returned`` notes it), then still."""
    action = np.zeros((1, 4, 2))
    if 20 <= step < 42:
        action[0, 1] = [-1.0, 0.0]
    elif step >= 42 and not returned:
        if core.world.drone_pos[0, 1, 0] < 0.68:
            action[0, 1] = [1.0, 0.0]
        else:
            returned.append(True)
    return action


def test_the_state_holds_the_hold_the_success_test_counts() -> None:
    core = core_for(CLOCKS)
    entry = core.state_layout["success_hold"]
    assert entry.stop == core.state_size  # appended after time_left
    assert core.global_state()[0, entry.offset] == 0.0  # at reset
    dt = core.config.world.env.dt
    held, seen, returned = 0.0, [], []
    for step in range(600):
        result = core.step(action_for(step, core, returned))
        # The spacing test, computed here from the drones' positions, not read from the core.
        held = held + dt if 0.8 * 0.7 < closest_pair(core) < 0.8 * 1.3 else 0.0
        expected = 1.0 if held >= HOLD - 1e-9 else held / HOLD
        value = float(core.global_state()[0, entry.offset])
        assert value == pytest.approx(expected, abs=1e-6)
        assert bool(result.endings["success"][0]) == (value == 1.0)  # success on the step it reads 1
        seen.append(value)
        if result.terminated[0]:
            break
    assert result.endings["success"][0] and seen[-1] == 1.0
    rises = seen[:20]
    assert all(b > a for a, b in zip(rises, rises[1:], strict=False))
    assert rises[-1] == pytest.approx(20 * dt / HOLD)
    broken = seen.index(0.0)
    assert 20 < broken < 60  # the spacing broke while drone 1 closed in, and the hold restarted from 0
    back = broken + seen[broken:].index(next(v for v in seen[broken:] if v > 0))
    assert len(seen) - back == round(HOLD / dt)  # a whole hold again, from 0, before the success
    assert max(seen[:-1]) < 1.0


def test_without_a_spacing_test_the_entry_stays_zero_and_a_zero_hold_reads_the_test_itself() -> None:
    core = core_for(CLOCKS, dataclasses.replace(TERM, success_spacing_tolerance=None))
    for _ in range(10):
        core.step(np.zeros((1, 4, 2)))
    assert core.global_state()[0, core.state_layout["success_hold"].offset] == 0.0
    zero = dataclasses.replace(TERM, success_spacing_hold=0.0)
    np.testing.assert_array_equal(hold_progress(np.array([0.0, 1 / 60]), zero), [0.0, 1.0])
    np.testing.assert_array_equal(hold_progress(np.array([0.0, 0.75, 9.0]), TERM), [0.0, 0.5, 1.0])


def test_off_by_default_and_in_the_paper_preset_and_the_state_is_as_before() -> None:
    assert env_config(compose()).obs.critic_clocks is False
    assert env_config(compose(["+experiment=paper"])).obs.critic_clocks is False
    assert env_config(compose(["+experiment=paper", "+ablation=critic_clocks"])).obs.critic_clocks is True
    world = WorldConfig()
    plain, clocked = state_layout(world, OBS), state_layout(world, CLOCKS)
    assert plain.names == PLAIN_STATE
    assert plain.size == 2 * 12 + 2 * 12 + 12 + 2 * 16 + 2 * 16 + 2 + 1
    assert clocked.names == (*PLAIN_STATE, "success_hold") and clocked.size == plain.size + 1
    # Off, every entry is what it was; on, the same entries with one more at the end; the actors see the same.
    off, on = core_for(OBS), core_for(CLOCKS)
    rng = np.random.default_rng(0)
    for _ in range(40):
        action = rng.uniform(-1, 1, (1, 4, 2))
        a, b = off.step(action), on.step(action)
        np.testing.assert_array_equal(a.obs, b.obs)
        np.testing.assert_array_equal(a.reward, b.reward)
        np.testing.assert_array_equal(off.global_state(), on.global_state()[:, :-1])


def _paper_level_one(seed: int) -> HerdingEnvCore:
    plan = plan_training(compose(["+experiment=paper", "+ablation=critic_clocks", f"seed={seed}"]))
    core = HerdingEnvCore(plan.env, 3, seed=plan.seed)
    core.set_task(plan.tasks[0])  # formation-1: the 10-s spacing hold
    core.reset()
    return core


def gather(core: HerdingEnvCore, rng: np.random.Generator) -> np.ndarray:
    """Each world's drones towards their centroid (the grid's 1.75 m closes in) until its closest two are
    within 0.9 m, then still; plus a little noise."""
    pos, mask = core.world.drone_pos, core.world.drone_mask
    centroid = (pos * mask[..., None]).sum(1) / mask.sum(1)[:, None]
    d = np.linalg.norm(pos[:, :, None] - pos[:, None], axis=-1)
    pair = mask[:, :, None] & mask[:, None] & ~np.eye(mask.shape[1], dtype=bool)
    apart = np.where(pair, d, np.inf).min((1, 2)) > 0.9
    toward = np.clip((centroid[:, None] - pos) / 2.0, -0.4, 0.4) * apart[:, None, None]
    return toward + rng.uniform(-0.02, 0.02, pos.shape)


def test_same_seed_same_state_and_a_restored_core_keeps_its_hold() -> None:
    a, b = _paper_level_one(0), _paper_level_one(0)
    rng_a, rng_b = np.random.default_rng(1), np.random.default_rng(1)
    entry = a.state_layout["success_hold"].offset
    for _ in range(60):
        a.step(gather(a, rng_a))
        b.step(gather(b, rng_b))
        np.testing.assert_array_equal(a.global_state(), b.global_state())
    assert (a.global_state()[:, entry] > 0).any()  # some world is into its hold
    # A core restored from a's state (a checkpoint's episodes in progress) goes on with a's hold timers.
    c, saved = _paper_level_one(5), a.get_state()
    c.set_state(saved)
    np.testing.assert_array_equal(c.global_state(), a.global_state())
    rng_c, held = np.random.default_rng(2), []
    for _ in range(90):
        action = gather(a, rng_c)
        ra, rc = a.step(action), c.step(action)
        np.testing.assert_array_equal(ra.terminated, rc.terminated)
        np.testing.assert_array_equal(a.global_state(), c.global_state())
        held.append(a.global_state()[:, entry])
    assert np.max(held) > 0 and np.min(held) == 0  # the holds went on, then broke, in a and c alike
    # A state saved before the timer was kept restarts every hold at 0.
    c.set_state({k: v for k, v in saved.items() if k != "spacing_held"})
    assert not c.global_state()[:, entry].any()
    c.set_state(saved)
    assert c.global_state()[:, entry].any()


def test_a_bad_value_is_refused_in_one_line() -> None:
    with pytest.raises(
        ConfigError, match=r"^obs.critic_clocks='yes' has the wrong type: expected true or false"
    ):
        env_config(compose(["obs.critic_clocks=yes"]))
    with pytest.raises(ConfigError, match=r"^obs.critic_clocks=1 is out of range: allowed true or false"):
        CLOCKS.__class__(**{**dataclasses.asdict(CLOCKS), "critic_clocks": 1}).validate(WorldConfig())


def test_a_smoke_run_with_clocks_trains_and_its_checkpoint_plays_and_refuses_a_clockless_init(
    tmp_path: Path, monkeypatch
) -> None:
    monkeypatch.chdir(tmp_path)
    args = [*TINY_TRAIN, "curriculum.stop_level=0"]
    (outcome,) = train_from_args([*args, "obs.critic_clocks=true"])
    assert outcome.ok
    run = Path(outcome.output_dir)
    final = run / "checkpoints" / "final.zip"
    assert read_state(final)["config"]["obs"]["critic_clocks"] is True
    plan = plan_training(compose(args))
    data, _ = load_zip(final)
    assert data["observation_space"].shape == (slot_size(plan.env) + 1,)  # one more value: the hold
    # Evaluation plays the actor alone, on the drones' own observations (no global state).
    folder = evaluate([f"run={run}", "eval.drone_counts=[4]", "eval.episodes=2", "eval.episode_seconds=3"])
    with open(folder / "episodes.csv") as fh:
        assert len(list(csv.DictReader(fh))) == 2
    # A run without clocks cannot start from its weights (its critic reads one value less): one line.
    runs = sorted((tmp_path / "runs").rglob("*-smoke"))
    with pytest.raises(
        CheckpointError, match=r"trained with obs.critic_clocks=true, .*add obs.critic_clocks=true"
    ) as caught:
        train_from_args([*args, f"init_from={final}"])
    assert "\n" not in str(caught.value)
    assert sorted((tmp_path / "runs").rglob("*-smoke")) == runs  # no folder made for it


def _initial_policy(*extra: str):
    from herdctl.train.trainer import Trainer

    plan = plan_training(compose(["+experiment=paper", "algo.n_worlds=2", "seed=3", *extra]))
    trainer = Trainer(plan, None, init_from=None)  # type: ignore[arg-type]  # no run folder is written
    try:
        return trainer.model.policy, th.get_rng_state(), trainer.herding.actor_obs_dim
    finally:
        trainer.herding.close()


def test_with_clocks_a_run_starts_from_the_same_networks_and_random_streams() -> None:
    plain, plain_rng, local = _initial_policy()
    clocked, clocked_rng, _ = _initial_policy("+ablation=critic_clocks")
    a, b = plain.state_dict(), clocked.state_dict()
    assert a.keys() == b.keys()
    first = "mlp_extractor.value_net.0.weight"
    for name in a:
        if name == first:
            assert b[name].shape[1] == a[name].shape[1] + 1
            assert th.equal(b[name][:, :-1], a[name]) and not b[name][:, -1].any()
        else:
            assert th.equal(a[name], b[name]), name
    assert th.equal(plain_rng, clocked_rng)  # SB3's sampling goes on from the same torch stream
    # So the initial critic values a state alike, whatever the hold: the hold's weights are learnt.
    obs = th.rand(5, a[first].shape[1])
    held = th.cat([obs, th.ones(5, 1)], dim=1)
    with th.no_grad():
        assert th.equal(plain.predict_values(obs), clocked.predict_values(held))
        assert th.equal(plain.mlp_extractor.forward_actor(obs), clocked.mlp_extractor.forward_actor(held))
    assert local < a[first].shape[1]
