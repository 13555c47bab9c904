"""The drive task (task=drive, issue 16): the goal paddock's placement, its metrics, its success ending and
reward terms, the paddock in the observation, Strombom's drive to it, the evaluation's goal columns and the
drive curriculum from an encirclement checkpoint (its networks widened to the paddock's inputs)."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest
from conftest import TINY_TRAIN

from herdctl import metrics
from herdctl.config.hydra import compose
from herdctl.config.schema import world_config
from herdctl.control import StrombomConfig, StrombomController
from herdctl.env import HerdingEnvCore
from herdctl.env.config import env_config
from herdctl.env.rewards import goal_progress
from herdctl.errors import ConfigError
from herdctl.evaluate.command import evaluate
from herdctl.tracking import McapLogReader
from herdctl.tracking.formats import HERD_COLUMNS
from herdctl.world import HerdingWorld


def test_encircle_is_the_default_and_has_no_paddock() -> None:
    world = HerdingWorld(world_config(compose([])), 2, seed=0)
    world.reset(scenario_ids=np.arange(2))
    assert not world.has_goal and not world.goal_centre.any()


def test_the_paddock_lies_its_distance_beyond_the_herd_seen_from_the_drones_spawn() -> None:
    world = HerdingWorld(world_config(compose(["task=drive"])), 5, seed=3)
    world.reset(scenario_ids=np.arange(5))
    centre = world.cattle_pos.mean(1)  # the spawn herds, at rest: their centres
    offset = world.goal_centre - centre
    np.testing.assert_allclose(np.linalg.norm(offset, axis=-1), 15.0, atol=0.3)  # spawn centre vs mean
    unit = centre / np.linalg.norm(centre, axis=-1, keepdims=True)
    assert ((offset * unit).sum(-1) > 0.99 * np.linalg.norm(offset, axis=-1)).all()  # on the ray, beyond


def test_a_random_bearing_follows_the_scenario_alone() -> None:
    config = world_config(compose(["task=drive", "env.goal.bearing=random", "env.goal.distance=10"]))
    a, b = HerdingWorld(config, 3, seed=3), HerdingWorld(config, 2, seed=3)
    a.reset(scenario_ids=np.array([7, 8, 9]))
    b.reset(scenario_ids=np.array([9, 7]))
    np.testing.assert_array_equal(a.goal_centre[[2, 0]], b.goal_centre)
    herd = a.cattle_pos.mean(1)
    bearings = np.arctan2(*(a.goal_centre - herd).T[::-1])
    assert len(set(np.round(bearings, 3))) == 3


def test_goal_fraction_and_strays_on_a_built_herd() -> None:
    cows = np.array([[[0.0, 0.0], [1.0, 0.0], [3.9, 0.0], [4.1, 0.0], [10.0, 0.0], [10.5, 0.0]]])
    inside = metrics.inside_goal(cows, np.zeros((1, 2)), 4.0)
    assert inside.tolist() == [[True, True, True, False, False, False]]
    assert metrics.goal_fraction(cows, np.zeros((1, 2)), 4.0)[0] == pytest.approx(0.5)
    # Groups at 1.2 m: {0, 1}, {2, 3}, {4, 5}, the largest the first (a tie goes to the lowest label).
    assert metrics.stray_cows(cows, 1.2)[0] == 4
    assert metrics.stray_cows(cows, 1.2, inside)[0] == 3  # cow 2 is penned, not lost


def test_the_compiled_goal_metrics_are_the_numpy_code_bit_for_bit() -> None:
    """step_kernel.goal_metrics (the step's paddock share and goal distance in one pass) against
    metrics.goal_fraction and HerdingEnvCore._goal_distance: random herds, cows on the paddock's edge."""
    from herdctl.world.step_kernel import goal_metrics

    core = HerdingEnvCore(env_config(compose(["task=drive", "reward=drive"])), 1, seed=0)
    rng = np.random.default_rng(3)
    for worlds, n, radius in ((1, 1, 4.0), (1, 200, 4.0), (3, 16, 2.5), (7, 33, 0.3), (2, 9, 0.0)):
        cows = rng.normal(0.0, 3.0, (worlds, n, 2))
        centre = rng.normal(0.0, 2.0, (worlds, 2))
        angle = rng.uniform(0.0, 2.0 * np.pi, (worlds, n // 3))
        cows[:, : n // 3] = centre[:, None] + radius * np.stack((np.cos(angle), np.sin(angle)), axis=-1)
        cows[:, n // 2] = centre + [radius, 0.0]  # exactly on the edge: in
        herd = cows.mean(1)
        core.world.goal_centre = centre
        fraction, distance = goal_metrics(cows, centre, radius, herd)
        assert fraction.tobytes() == metrics.goal_fraction(cows, centre, radius).tobytes()
        assert distance.tobytes() == core._goal_distance(herd).tobytes()
        assert 0.0 < fraction.max()  # some cows in


def test_the_drive_step_takes_the_enclosure_only_where_an_ending_pays_from_it(monkeypatch) -> None:
    """task=drive's success is the paddock's: its ordinary steps skip the enclosure (a winding number per
    cow); a step that ends an episode in success takes every world's, as the terminal bonus reads it."""
    calls = []
    effectiveness = metrics.effectiveness

    def counted(*args):  # noqa: ANN002, ANN202
        calls.append(len(args[0]))
        return effectiveness(*args)

    monkeypatch.setattr(metrics, "effectiveness", counted)
    cfg = compose(["task=drive", "reward=drive", "drones.min=4", "drones.max=4"])
    core = HerdingEnvCore(env_config(cfg), 2, seed=0)
    core.reset(scenario_ids=np.arange(2), drone_counts=4)
    for _ in range(3):
        assert not core.step(np.zeros((2, core.n_slots, 2))).endings["success"].any()
    assert calls == []
    # A herding part that reads the enclosed fraction, a success at once, part of a herd enclosed.
    cfg = compose(
        [
            "task=drive",
            "reward=drive",
            "drones.min=4",
            "drones.max=4",
            "env.cattle.count=17",
            "termination.success_goal_fraction=0.01",
            "reward.terminal.herded_all_bonus=1.0",
            "reward.terminal.herded_none_penalty=-2.0",
        ]
    )
    core = HerdingEnvCore(env_config(cfg), 2, seed=0)
    square = np.array([[-3.0, -3.0], [3.0, -3.0], [3.0, 3.0], [-3.0, 3.0]])
    cows = np.random.default_rng(5).uniform(-6.0, 6.0, (2, core.world.n_cows, 2))  # 4 of 17 enclosed
    core.reset_scene(np.stack([square, square * 0.05]), np.ones((2, 4), dtype=bool), cows)
    core.world.goal_centre[:] = cows.mean(1)  # a paddock on each herd: success on the first step
    result = core.step(np.zeros((2, core.n_slots, 2)))
    assert result.endings["success"].all() and calls == [2]
    w = core.world
    percent = effectiveness(w.drone_pos, w.cattle_pos, w.drone_mask)
    assert 0.0 < percent[0] < 100.0 and percent[1] == 0.0
    herding = percent[0] / 100.0  # f x herded_all_bonus (1)
    assert result.terms["terminal_herding"][:, 0].tolist() == [herding, -2.0]
    inside = metrics.enclosed(w.drone_pos, w.cattle_pos, w.drone_mask)[0].mean()
    assert herding != inside  # (the percentage's bits, not the mean's: 17 cows tell them apart)


def test_the_goal_terms_and_the_success_ending() -> None:
    assert goal_progress(np.array([4.0, 6.0, 9.0]), np.array([5.0, 5.0, 5.0]), 2.0).tolist() == [
        0.5,
        -0.5,
        -1.0,
    ]
    cfg = compose(["task=drive", "reward=drive", "drones.min=4", "drones.max=4"])
    core = HerdingEnvCore(env_config(cfg), 2, seed=0)
    core.reset(scenario_ids=np.arange(2), drone_counts=4)
    w = core.world
    # World 0's herd and drones are moved into its paddock; world 1's stay where they spawned, 15 m away.
    offset = w.goal_centre[0] - w.cattle_pos[0].mean(0)
    w.cattle_pos[0] += offset
    w.drones.reset(np.array([0]), w.drone_pos[:1] + offset, w.drone_mask[:1])
    result = core.step(np.zeros((2, w.n_slots, 2)))
    assert result.endings["success"].tolist() == [True, False]
    assert result.terminated.tolist() == [True, False]
    np.testing.assert_allclose(result.terms["goal_fraction"][:, :4], [[1.0] * 4, [0.0] * 4])
    assert result.terms["terminal_success"][0, 0] == 100.0  # reward=drive's success bonus
    # Without the paddock the goal terms and the success test are refused by name.
    with pytest.raises(ConfigError, match=r"reward.weights.goal_progress=1.0 .* \(task=drive\)"):
        env_config(compose(["reward=drive"]))
    with pytest.raises(ConfigError, match=r"termination.success_goal_fraction=0.9 .* \(task=drive\)"):
        env_config(compose(["termination.success_goal_fraction=0.9"]))


def test_strombom_drives_on_an_arc_behind_the_herd_towards_the_paddock() -> None:
    cows = np.stack(np.meshgrid(np.arange(4.0), np.arange(4.0)), -1).reshape(1, 16, 2) * 0.5
    cows += np.array([5.0, 0.0]) - cows[0].mean(0)  # GCM at (5, 0); the goal at the origin: behind is +x
    drones = np.array([[[9.0, -3.0], [9.0, 0.5], [9.0, 3.0]]])
    plan = StrombomController(StrombomConfig(mode="drive", drive_arc=2 * np.pi / 3)).plan(
        drones, np.ones((1, 3), dtype=bool), cows, 1.0, np.zeros((1, 2))
    )
    assert plan.driving.all() and not plan.collecting.any()
    # 120 degrees centred on +x, in the drones' angular order, each 0.8 m behind the herd's edge.
    np.testing.assert_allclose(plan.goal_bearing[0], np.radians([-60.0, 0.0, 60.0]), atol=1e-12)
    rel = cows[0] - cows[0].mean(0)
    for i, angle in enumerate(plan.goal_bearing[0]):
        edge = (rel @ np.array([np.cos(angle), np.sin(angle)])).max()
        assert plan.goal_radius[0, i] == pytest.approx(edge + 0.8)
    with pytest.raises(ValueError, match="mode=drive needs a goal paddock"):
        StrombomController(StrombomConfig(mode="drive")).plan(drones, np.ones((1, 3), bool), cows, 1.0)


def test_strombom_brings_the_herd_into_a_near_paddock() -> None:
    config = world_config(compose(["task=drive", "env.goal.distance=6", "drones.min=8", "drones.max=8"]))
    world = HerdingWorld(config, 2, seed=1)
    world.reset(scenario_ids=np.arange(2), drone_counts=8)
    controller = StrombomController(StrombomConfig())  # mode auto: drives, as the world has a paddock
    controller.reset(world)
    start = metrics.goal_fraction(world.cattle_pos, world.goal_centre, world.goal_radius)
    for _ in range(int(45 * 60)):
        world.step(controller.act(world))
    end = metrics.goal_fraction(world.cattle_pos, world.goal_centre, world.goal_radius)
    assert (start < 0.2).all() and (end >= 0.8).all()


def test_eval_of_the_drive_task_writes_the_goal_metrics(tmp_path: Path) -> None:
    small = [
        "eval.episodes=2",
        "eval.drone_counts=[4]",
        "eval.episode_seconds=3",
        "eval.trajectory_episodes=0",
    ]
    folder = evaluate(["task=drive", "controller=strombom", *small, f"out={tmp_path / 'd'}"])
    with open(folder / "episodes.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 2 and all(name in rows[0] for name in HERD_COLUMNS)
    assert {r["task"] for r in rows} == {"drive"} and {r["herd_size"] for r in rows} == {"16"}
    for r in rows:  # 3 s cannot bring a herd 15 m: nothing in yet, times never reached
        assert float(r["goal_fraction_final"]) == 0.0 and float(r["goal_time_90_s"]) == -1.0
        assert 0.0 <= float(r["max_cow_speed"]) <= 0.2 + 1e-9
        assert 11.0 < float(r["goal_distance_final"]) < 19.0
    summary = json.loads((folder / "summary.json").read_text())
    assert summary["task"] == "drive" and summary["goal"]["distance"] == 15.0
    assert summary["rows"][0]["goal_80_rate"] == 0.0
    messages = [m.data for m in McapLogReader(folder / "logs" / "eval.mcap").iter_messages("/eval/episodes")]
    assert len(messages) == 2 and messages[0]["goal"]["radius"] == 4.0
    assert messages[0]["series"]["goal_fraction"][0] == 0.0
    # The encircle task keeps the columns, with nothing of a paddock in them.
    folder = evaluate(["controller=strombom", *small[1:], "eval.episodes=1", f"out={tmp_path / 'e'}"])
    with open(folder / "episodes.csv") as fh:
        row = next(csv.DictReader(fh))
    assert (
        row["task"] == "encircle" and row["goal_fraction_final"] == "nan" and row["goal_time_80_s"] == "-1.0"
    )


def test_the_drive_curriculum_trains_from_an_encirclement_checkpoint(tmp_path: Path, monkeypatch, tiny_run):
    from herdctl.evaluate.plan import plan_evaluation
    from herdctl.tracking import RunFolder
    from herdctl.tracking.checkpoint import read_state
    from herdctl.train.launch import train_from_args

    monkeypatch.chdir(tmp_path)
    start = Path(tiny_run.output_dir) / "checkpoints" / "final.zip"
    args = [*TINY_TRAIN, "task=drive", "reward=drive", "curriculum=drive", f"init_from={start}"]
    args += ["curriculum.stop_level=0", "curriculum.budget_scale=0.0002"]
    (outcome,) = train_from_args(args)
    run = RunFolder.open(outcome.output_dir)
    assert run.manifest.status.value == "completed"
    assert sorted(p.name for p in run.checkpoints_dir.glob("level-*.zip")) == ["level-1-drive-half.zip"]
    # The encirclement checkpoint read no paddock; the drive run's networks do (widened, then trained).
    names = [s["name"] for s in read_state(run.checkpoints_dir / "final.zip")["observation_layout"]]
    assert "goal_xy" in names and "goal_xy" not in [
        s["name"] for s in read_state(start)["observation_layout"]
    ]
    # Evaluated with run=, it plays the drive's 180-s episodes (the fresh composition's eval would be 80 s).
    assert plan_evaluation([f"run={outcome.output_dir}"]).eval.episode_seconds == 180.0
    assert (
        plan_evaluation([f"run={outcome.output_dir}", "eval.episode_seconds=3"]).eval.episode_seconds == 3.0
    )
    assert plan_evaluation([f"run={start.parent.parent}"]).eval.episode_seconds == 80.0
    with pytest.raises(ConfigError, match="reward=drive"):
        train_from_args([*TINY_TRAIN, "task=drive", "curriculum=drive", f"init_from={start}"])


def test_the_paddock_is_in_the_observation_and_the_global_state() -> None:
    """obs.goal (on with task=drive): each flying drone's vector to its paddock's centre over cattle_range,
    onto the unit disc; the global state's, from the herd centroid over state_range; 0 in padded slots."""
    config = env_config(compose(["task=drive", "reward=drive", "env.goal.bearing=random"]))
    assert config.obs.goal and "goal_xy" in config_names(config)
    core = HerdingEnvCore(config, 4, seed=2)
    core.reset()
    rng = np.random.default_rng(0)
    for _ in range(3):
        core.step(rng.uniform(-1, 1, (4, core.n_slots, 2)))
    obs, state, w = core._obs, core.global_state(), core.world
    assert (~w.drone_mask).any()  # padded slots among them (4-12 drones in 12 slots)
    goal = core.layout["goal_xy"].index
    rel = w.goal_centre[:, None, :] - w.drone_pos
    expected = rel / np.maximum(np.linalg.norm(rel, axis=-1, keepdims=True), config.obs.cattle_range)
    expected[~w.drone_mask] = 0.0
    assert np.abs(expected).max() > 0.3  # the paddock is 15 m from the herd: not near zero
    np.testing.assert_allclose(obs[..., goal], expected, atol=1e-6)
    herd = w.goal_centre - w.cattle_pos.mean(1)
    herd = herd / np.maximum(np.linalg.norm(herd, axis=-1, keepdims=True), config.obs.state_range)
    np.testing.assert_allclose(state[:, core.state_layout["goal_xy"].index], herd, atol=1e-6)
    # Without it (the encirclement default) neither holds the slice; without a paddock it is refused.
    assert "goal_xy" not in config_names(env_config(compose([])))
    with pytest.raises(
        ConfigError, match=r"obs.goal=True is out of range: allowed false unless .*task=drive"
    ):
        env_config(compose(["obs.goal=true"]))


def config_names(config) -> list[str]:  # noqa: ANN001
    from herdctl.env.layout import observation_layout, state_layout

    return [
        *observation_layout(config.obs, config.world).names,
        *state_layout(config.world, config.obs).names,
    ]


def test_an_encirclement_checkpoint_widens_to_the_paddocks_inputs(tiny_run) -> None:
    """init_from only: the widened networks give the checkpoint's actions and values, whatever the paddock
    inputs hold, and every trained weight where it was; resuming never widens."""
    import torch as th

    from herdctl.tracking.checkpoint import CheckpointError, load_zip
    from herdctl.train.checks import check_checkpoint, checkpoint_widening
    from herdctl.train.plan import plan_training
    from herdctl.train.policy import SharedActorCentralCriticPolicy
    from herdctl.train.widen import ACTOR_FIRST, CRITIC_FIRST

    start = Path(tiny_run.output_dir) / "checkpoints" / "final.zip"
    plan = plan_training(compose([*TINY_TRAIN, "task=drive", "reward=drive", "curriculum=drive"]))
    with pytest.raises(CheckpointError, match="another observation layout .*goal_xy"):
        check_checkpoint(start, plan)  # as a resume: refused
    state = check_checkpoint(start, plan, widen=True)
    spread = checkpoint_widening(state, plan)
    assert spread is not None and spread.added == ("goal_xy", "state/goal_xy")
    assert checkpoint_widening(state, plan_training(compose(list(TINY_TRAIN)))) is None  # nothing added
    _, params = load_zip(start)
    old, new = params["policy"], spread.widen(params["policy"])
    for key, layout, narrow in (
        (ACTOR_FIRST, spread.actor, spread.narrow_actor),
        (CRITIC_FIRST, spread.slot, spread.narrow_slot),
    ):
        assert new[key].shape == (old[key].shape[0], layout.size)
        for piece in narrow:
            assert th.equal(new[key][:, layout[piece.name].index], old[key][:, piece.index])
        added = [layout[name] for name in spread.added if name in layout.names]
        assert added and all(not new[key][:, a.index].any() for a in added)
    assert all(th.equal(new[k], old[k]) for k in old if k not in (ACTOR_FIRST, CRITIC_FIRST))

    def policy(slot_layout, weights):  # noqa: ANN001, ANN202
        from gymnasium import spaces

        from herdctl.train.plan import policy_kwargs

        actor = spread.actor if slot_layout is spread.slot else spread.narrow_actor
        net = SharedActorCentralCriticPolicy(
            spaces.Box(-1.0, 1.0, (slot_layout.size,), dtype=np.float32),
            spaces.Box(-1.0, 1.0, (2,), dtype=np.float32),
            lambda _: 3e-4,
            **policy_kwargs(plan.algo, actor.size),
        )
        net.load_state_dict(weights)
        return net

    wide, narrow = policy(spread.slot, new), policy(spread.narrow_slot, old)
    x = th.from_numpy(np.random.default_rng(1).uniform(-1, 1, (64, spread.slot.size)).astype(np.float32))
    keep = th.tensor(
        [i for p in spread.narrow_slot for i in range(*spread.slot[p.name].index.indices(spread.slot.size))]
    )
    with th.no_grad():
        means = (
            wide.get_distribution(x).distribution.mean,
            narrow.get_distribution(x[:, keep]).distribution.mean,
        )
        values = (wide.predict_values(x), narrow.predict_values(x[:, keep]))
    for a, b in (means, values):
        np.testing.assert_allclose(a.numpy(), b.numpy(), atol=1e-6)
    assert not np.allclose(means[0].numpy(), 0.0)  # (trained weights: not a trivially equal output)
