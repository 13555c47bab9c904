"""The paper's setup as the paper and its authors' code specify (issue 13): each mechanism the paper preset
added, the presets' fit, and a tiny +experiment=paper run through the whole curriculum."""

from __future__ import annotations

import dataclasses
import functools
from pathlib import Path

import numpy as np
import pytest

from herdctl.cli import main
from herdctl.config.defaults import preset_config
from herdctl.config.hydra import compose
from herdctl.config.schema import DronesConfig, EnvConfig, ScenarioConfig, ShieldConfig, WorldConfig
from herdctl.env import HerdingEnvCore, reward_model
from herdctl.env import rewards as env_rewards
from herdctl.env.config import (
    CentroidConfig,
    DroneDroneSpacingConfig,
    HerdingEnvConfig,
    RewardConfig,
    RewardWeightsConfig,
    TaskConfig,
    TerminationConfig,
    env_config,
    paper_reward,
)
from herdctl.env.terminations import success_condition
from herdctl.errors import ConfigError
from herdctl.train.curriculum import SuccessConfig, episode_success
from herdctl.train.launch import train_from_args
from herdctl.train.plan import plan_training
from herdctl.world.scenario import drone_grid, sample_scenarios

ONLY = {
    name: 0.0 for name in RewardWeightsConfig().as_dict()
}  # every weight 0, to switch terms on one by one


def weights(**on: float) -> RewardWeightsConfig:
    return RewardWeightsConfig(**(ONLY | on))


def core_for(
    n_drones: int,
    reward: RewardConfig | None = None,
    termination: TerminationConfig | None = None,
    seconds: float = 20.0,
) -> HerdingEnvCore:
    """One world with ``n_drones`` drones (kinematic, no shield), far from a still herd; the paper's reward
    unless ``reward`` says otherwise."""
    off = preset_config(ShieldConfig, "shield", "shield/off")
    world = WorldConfig(drones=DronesConfig(min=n_drones, max=n_drones), shield=off)
    term = termination or TerminationConfig()
    task = TaskConfig(
        reward=reward or paper_reward(),
        termination=dataclasses.replace(term, episode_seconds=seconds),
        drones=world.drones,
    )
    return HerdingEnvCore(HerdingEnvConfig(world=world, task=task), 1, seed=0)


def place(core: HerdingEnvCore, drones: np.ndarray, cows: np.ndarray) -> None:
    mask = np.ones((1, core.n_slots), dtype=bool)
    core.reset_scene(drones[None], mask, cows[None])


def herd_at(x: float, y: float, n: int = 16) -> np.ndarray:
    """A 4 x 4 block of cows 0.9 m apart centred on (x, y)."""
    g = (np.arange(4) - 1.5) * 0.9
    return np.stack(np.meshgrid(g, g), -1).reshape(-1, 2)[:n] + [x, y]


# -- spawn ---------------------------------------------------------------------------------------------------
def test_the_authors_grid_one_row_up_to_four_then_two_rows():
    np.testing.assert_allclose(drone_grid(4, 1.75), [[0, 0], [1.75, 0], [3.5, 0], [5.25, 0]])
    seven = drone_grid(7, 1.75)
    np.testing.assert_allclose(seven[:3], [[0, 0], [1.75, 0], [3.5, 0]])  # 7 // 2 = 3 in the first row
    np.testing.assert_allclose(seven[3:], [[0, 1.75], [1.75, 1.75], [3.5, 1.75], [5.25, 1.75]])


def test_grid_spawn_follows_each_scenarios_drone_count_and_keeps_the_herd():
    # spawn_clearance 0, as +experiment=paper (the authors' spawn): then no herd is moved for its drones
    grid = WorldConfig(env=EnvConfig(scenario=ScenarioConfig(drone_spawn="grid", spawn_clearance=0.0)))
    box = WorldConfig(env=EnvConfig(scenario=ScenarioConfig(spawn_clearance=0.0)))
    ids = np.arange(40)
    a = sample_scenarios(grid, 3, ids)
    for row, count in enumerate(a.drone_count):
        np.testing.assert_allclose(a.drone_xy[row, :count], drone_grid(int(count), 1.75))
        d = np.linalg.norm(a.drone_xy[row, :count, None] - a.drone_xy[row, None, :count], axis=-1)
        assert d[~np.eye(count, dtype=bool)].min() == pytest.approx(1.75)
    b = sample_scenarios(box, 3, ids)
    np.testing.assert_array_equal(a.cattle_xy, b.cattle_xy)  # the herd does not depend on the spawn
    np.testing.assert_array_equal(a.drone_count, b.drone_count)
    forced = sample_scenarios(grid, 3, ids[:3], drone_counts=12)
    np.testing.assert_allclose(forced.drone_xy[0], drone_grid(12, 1.75))
    with pytest.raises(ConfigError, match=r"env.scenario.drone_spawn='ring' is unknown: allowed box, grid"):
        env_config(compose(["env.scenario.drone_spawn=ring"]))


def test_the_box_spawn_stays_herdctls_default():
    assert env_config(compose()).world.env.scenario.drone_spawn == "box"
    paper = env_config(compose(["+experiment=paper"])).world.env.scenario
    assert (paper.drone_spawn, paper.drone_grid_spacing) == ("grid", 1.75)


# -- success endings and their bonus ------------------------------------------------------------------------
def square(side: float, x: float = 0.0) -> np.ndarray:
    return np.array([[0.0, 0.0], [side, 0.0], [side, side], [0.0, side]]) + [x, 0.0]


def test_spacing_success_needs_the_closest_pair_in_band_for_the_whole_hold():
    term = TerminationConfig(success_spacing_tolerance=0.2, success_spacing_hold=0.25, success_strict=True)
    core = core_for(4, termination=term)
    place(core, square(0.8), herd_at(10.0, 0.0))  # closest pair 0.8 m = d*
    still = np.zeros((1, 4, 2))
    ends = [core.step(still).endings["success"][0] for _ in range(16)]
    assert ends.index(True) == 14  # 0.25 s at 60 Hz: the 15th step, not before
    # A drone that drifts out of the band restarts the hold.
    core = core_for(4, termination=term)
    place(core, square(0.8), herd_at(10.0, 0.0))
    for _ in range(10):
        assert not core.step(still).endings["success"][0]
    place(core, square(1.2), herd_at(10.0, 0.0))  # a new episode, closest pair 1.2 m: outside 0.8 +- 20 %
    assert not any(core.step(still).endings["success"][0] for _ in range(30))


def test_success_strict_compares_like_the_authors_code():
    at_limit = np.array([0.3])
    strict = TerminationConfig(success_centroid_distance=0.3, success_strict=True)
    assert not success_condition(None, at_limit, strict)[0]  # strictly closer than 0.3 m: 0.3 is not
    assert success_condition(None, at_limit, TerminationConfig(success_centroid_distance=0.3))[0]
    eight_of_sixteen = np.array([50.0])
    strict = TerminationConfig(success_effectiveness=50.0, success_strict=True)
    assert not success_condition(eight_of_sixteen, at_limit, strict)[0]  # the code needs more than half
    assert success_condition(eight_of_sixteen, at_limit, TerminationConfig(success_effectiveness=50.0))[0]


def ring_around(n: int, radius: float, centre: np.ndarray) -> np.ndarray:
    a = np.linspace(0.0, 2 * np.pi, n, endpoint=False)
    return centre + radius * np.stack([np.cos(a), np.sin(a)], -1)


def test_a_success_ends_terminated_with_the_two_part_bonus_and_the_time_limit_earns_none():
    paper = env_config(compose(["+experiment=paper"])).task.reward
    term = TerminationConfig(success_effectiveness=20.0, success_strict=True)
    core = core_for(8, reward=dataclasses.replace(paper, weights=weights(terminal=1.0)), termination=term)
    cows = herd_at(10.0, 0.0)
    place(core, ring_around(8, 3.0, np.array([10.0, 0.0])), cows)  # every cow inside, centroids together
    result = core.step(np.zeros((1, 8, 2)))
    assert result.terminated[0] and not result.truncated[0] and result.endings["success"][0]
    # Centroid part: reached (50); herding part: every cow enclosed (200), for every drone.
    np.testing.assert_allclose(result.terms["terminal_centroid"][0], 50.0)
    np.testing.assert_allclose(result.terms["terminal_herding"][0], 200.0)
    np.testing.assert_allclose(result.reward[0], 250.0, rtol=1e-6)
    # No success test: the episode runs to its time limit, and the paper pays no bonus there.
    core = core_for(8, reward=dataclasses.replace(paper, weights=weights(terminal=1.0)), seconds=0.05)
    place(core, ring_around(8, 3.0, np.array([10.0, 0.0])), cows)
    results = [core.step(np.zeros((1, 8, 2))) for _ in range(3)]
    assert results[-1].truncated[0] and results[-1].endings["time_limit"][0]
    assert all((r.terms["terminal_herding"] == 0).all() for r in results)


def test_the_authors_one_part_bonus():
    authors = env_config(compose(["+experiment=paper", "reward=authors"])).task.reward
    only = dataclasses.replace(authors, weights=weights(terminal=1.0))
    cows = herd_at(10.0, 0.0)
    drones = ring_around(8, 3.0, np.array([10.0, 0.0]))
    core = core_for(8, reward=only, termination=TerminationConfig(success_effectiveness=20.0))
    place(core, drones, cows)
    result = core.step(np.zeros((1, 8, 2)))
    np.testing.assert_allclose(
        result.reward[0], 200.0, rtol=1e-6
    )  # 2 x 100 % (a level testing effectiveness)
    core = core_for(8, reward=only, termination=TerminationConfig(success_centroid_distance=0.6))
    place(core, drones, cows)
    result = core.step(np.zeros((1, 8, 2)))
    np.testing.assert_allclose(result.reward[0], 50.0, rtol=1e-6)  # a flat 50 elsewhere
    assert (result.terms["terminal_centroid"] == 0).all() and (result.terms["terminal_herding"] == 0).all()


# -- penalties, dense terms, neighbours -------------------------------------------------------------------
def test_every_truncation_costs_fifty_a_failure_and_the_time_limit_alike():
    paper = env_config(compose(["+experiment=paper"])).task.reward
    only = dataclasses.replace(paper, weights=weights(failure=50.0, time_limit=50.0))
    core = core_for(4, reward=only, seconds=0.05)
    place(core, square(3.0), herd_at(10.0, 0.0))
    results = [core.step(np.zeros((1, 4, 2))) for _ in range(3)]
    assert [r.truncated[0] for r in results] == [False, False, True]
    np.testing.assert_allclose(results[-1].reward[0], -50.0)
    assert all((r.reward == 0).all() for r in results[:-1])
    core = core_for(4, reward=only)
    collide = square(3.0)
    collide[1] = [0.1, 0.0]  # 0.1 m from drone 0: a collision
    place(core, collide, herd_at(10.0, 0.0))
    result = core.step(np.zeros((1, 4, 2)))
    assert result.terminated[0] and result.endings["collision"][0]
    np.testing.assert_allclose(result.reward[0], -50.0)
    np.testing.assert_allclose(result.terms["time_limit"][0], 0.0)


def test_the_dense_enclosure_term_is_the_enclosed_fraction_without_the_ring_terms():
    paper = env_config(compose(["+experiment=paper"])).task.reward
    core = core_for(8, reward=dataclasses.replace(paper, weights=weights(enclosure=1.0)))
    assert not core.reward_model.uses_ring and core.reward_model.needs_enclosure
    cows = herd_at(10.0, 0.0)
    cows[:4] += [20.0, 0.0]  # four cows well outside the ring
    place(core, ring_around(8, 3.0, np.array([10.0, 0.0])), cows)
    result = core.step(np.zeros((1, 8, 2)))
    np.testing.assert_allclose(result.terms["enclosure"][0], 12 / 16)
    np.testing.assert_allclose(result.reward[0], 12 / 16, rtol=1e-6)
    assert (result.terms["ring"] == 0).all() and (result.terms["proximity"] == 0).all()


def test_drone_drone_spacing_over_the_two_nearest_and_as_a_team_mean():
    # A row of drones 0.8 m apart: the end drones' two nearest are 0.8 and 1.6 m away, inner ones 0.8 and 0.8.
    row = np.stack([np.arange(4) * 0.8, np.zeros(4)], -1)
    p2 = DroneDroneSpacingConfig(neighbours=2, r_max=5.0)
    paper = dataclasses.replace(RewardConfig(), drone_drone=p2, weights=weights(drone_drone=1.0))
    core = core_for(4, reward=paper)
    place(core, row, herd_at(10.0, 0.0))
    terms = core.step(np.zeros((1, 4, 2))).terms["drone_drone"][0]
    peak = env_rewards.drone_drone_peak(p2)
    far = float(env_rewards.drone_drone_spacing(1.6, d_star=0.8, sigma=0.25, r_max=5.0)) / peak
    np.testing.assert_allclose(terms, [(1 + far) / 2, 1.0, 1.0, (1 + far) / 2], atol=1e-3)
    four = dataclasses.replace(paper, drone_drone=dataclasses.replace(p2, neighbours=4))
    core = core_for(4, reward=four)
    place(core, row, herd_at(10.0, 0.0))
    assert not np.allclose(core.step(np.zeros((1, 4, 2))).terms["drone_drone"][0], terms, atol=1e-3)
    team = dataclasses.replace(paper, team_average=True)
    core = core_for(4, reward=team)
    place(core, row, herd_at(10.0, 0.0))
    np.testing.assert_allclose(
        core.step(np.zeros((1, 4, 2))).terms["drone_drone"][0], terms.mean(), atol=1e-3
    )


def test_the_authors_centroid_term_saturates_at_a_fifth_of_top_speed():
    config = RewardConfig(centroid=CentroidConfig(gain=5.0, include_cattle_speed=False))
    model = reward_model.RewardModel(config, max_centroid_change=(2.5 + 0.2) / 60, max_drone_step=2.5 / 60)
    step = 2.5 / 60
    for progress, expected in ((0.2 * step, 1.0), (0.1 * step, 0.5), (-0.1 * step, -0.5), (step, 1.0)):
        value = env_rewards.centroid_progress(10.0 - progress, 10.0, model.max_centroid_change, 5.0)
        assert value == pytest.approx(expected)
    with pytest.raises(ValueError, match="needs max_drone_step"):
        reward_model.RewardModel(config, max_centroid_change=0.05)


def test_the_authors_spacing_functions():
    # DroneSpacingRewardFunction: G (sigma 0.4) + C + 0.3 L (r_max 5) + 0.1 (1 - |r - d*|), unnormalised.
    r = np.array([0.0, 0.8, 3.25])
    authors = env_rewards.drone_drone_spacing(
        r, d_star=0.8, sigma=0.4, r_max=5.0, long_range_gain=0.3, distance_bonus=0.1
    )
    g = np.exp(-0.5 * ((r - 0.8) / 0.4) ** 2)
    expected = g + [-1.0, 0.0, 0.0] + [0.0, 0.0, -0.3 * 0.5] + 0.1 * (1 - np.abs(r - 0.8))
    np.testing.assert_allclose(authors, expected)
    # SimpleSpacingReward: 1 inside 0.8 +- 30 %, -1 at 0 and at 7 m.
    simple = env_rewards.simple_spacing(np.array([0.0, 0.28, 0.56, 0.8, 1.04, 7.0]), tolerance=0.3)
    np.testing.assert_allclose(simple, [-1.0, 0.0, 1.0, 1.0, 1.0, -1.0], atol=1e-12)
    raw = reward_model.RewardModel(RewardConfig(normalise=False), max_centroid_change=0.05)
    assert raw.drone_drone_peak is None and raw.drone_cattle_peak is None


def test_the_ring_preset_no_longer_inherits_from_the_paper_one():
    ring = env_config(compose()).task.reward
    assert ring.drone_drone.neighbours == 4 and ring.drone_drone.r_max == 8.0 and not ring.team_average
    assert (ring.terminal.reached_bonus, ring.terminal.herded_all_bonus) == (5.0, 10.0)
    assert ring.terminal.on_time_limit and ring.centroid == CentroidConfig(
        gain=1.0, include_cattle_speed=True
    )
    paper = env_config(compose(["+experiment=paper"])).task.reward
    assert paper.drone_drone.neighbours == 2 and paper.drone_drone.r_max == 5.0 and paper.team_average


# -- the curriculum ------------------------------------------------------------------------------------------
def test_the_paper_curriculum_levels():
    plan = plan_training(compose(["+experiment=paper"]))
    levels, tasks = plan.curriculum.levels, plan.tasks
    assert [lv.phase for lv in levels] == ["formation"] * 3 + ["approach"] * 2 + ["herding"] * 2
    assert [lv.promotion.min_successes for lv in levels] == [100, 200, 300, 100, 400, 600, 600]
    assert all(lv.success.success_ending and lv.promotion.window == 1 for lv in levels)
    spacing = [(t.termination.success_spacing_tolerance, t.termination.success_spacing_hold) for t in tasks]
    assert spacing[:3] == [(0.3, 10.0), (0.25, 15.0), (0.2, 25.0)] and spacing[6] == (0.1, 0.0)
    assert [t.termination.success_centroid_distance for t in tasks[3:5]] == [0.6, 0.3]
    assert [t.termination.success_effectiveness for t in tasks[5:]] == [20.0, 50.0]
    assert all(t.termination.success_strict for t in tasks)
    assert [(t.drones.min, t.drones.max) for t in tasks] == [(4, 4)] * 5 + [(4, 12)] * 2
    w = [t.reward.weights for t in tasks]
    assert [x.enclosure for x in w] == [0, 0, 0, 0, 0, 1, 1] and [x.drone_cattle for x in w][-1] == 0.6
    assert [x.centroid for x in w] == [0, 0, 0, 1, 1, 1, 1] and {x.drone_drone for x in w} == {0.8}
    assert [x.alive for x in w] == [0, -0.05, -0.05, 0, -0.05, 0, -0.05]
    # Evaluation ends no episode by a level's success test.
    assert tasks[0].termination.without_success().success_spacing_tolerance is None


def test_a_level_is_passed_by_success_endings_only():
    failed = np.zeros(3, dtype=bool)
    xy, mask = np.zeros((3, 4, 2)), np.ones((3, 4), dtype=bool)
    ok = episode_success(
        SuccessConfig(success_ending=True), failed, xy, xy[:, :1], mask, 0.8, np.array([True, False, True])
    )
    assert ok.tolist() == [True, False, True]
    with pytest.raises(ValueError, match="needs each episode's ending"):
        episode_success(SuccessConfig(success_ending=True), failed, xy, xy[:, :1], mask, 0.8)


# -- presets that do not fit --------------------------------------------------------------------------------
@pytest.mark.parametrize("reward", ["ring"])
def test_a_reward_preset_the_curriculum_does_not_fit_is_refused_by_name(
    reward, tmp_path: Path, monkeypatch, capsys
) -> None:
    monkeypatch.chdir(tmp_path)
    message = rf"reward={reward} does not fit this curriculum: its levels set the weights of reward=paper"
    with pytest.raises(ConfigError, match=message):
        plan_training(compose(["+experiment=paper", f"reward={reward}"]))
    assert main(["train", "+experiment=paper", f"reward={reward}"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"error: reward={reward} does not fit this curriculum")
    assert not (tmp_path / "runs").exists()  # nothing half-made
    assert main(["config", "+experiment=paper", f"reward={reward}"]) == 2


def test_presets_that_fit_compose_to_what_was_asked():
    authors = plan_training(compose(["+experiment=paper", "reward=authors"]))
    assert authors.env.task.reward.preset == "authors" and authors.tasks[5].reward.weights.enclosure == 1.0
    ring_curriculum = plan_training(compose(["+experiment=paper", "curriculum=ring"]))
    assert ring_curriculum.env.task.reward.preset == "paper" and len(ring_curriculum.tasks) == 7
    herdctl_ppo = plan_training(compose(["+experiment=paper", "algo=ppo"]))
    assert herdctl_ppo.algo.n_worlds == 256 and herdctl_ppo.env.task.reward.team_average


# -- the whole curriculum, tiny ------------------------------------------------------------------------------
TINY_PAPER = (
    "+experiment=paper",
    "curriculum.budget_scale=0.00005",  # 400 / 800 agent-steps a level
    "curriculum.episode_scale=0.05",  # 2-4 s episodes
    "algo.n_worlds=2",
    "algo.n_steps=16",
    "algo.n_epochs=1",
    "algo.env_processes=1",
    "algo.torch_threads=1",
    "train.display=plain",
    "train.checkpoint_every=0",
)


def test_a_tiny_paper_run_trains_through_all_seven_levels(tmp_path: Path, monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)
    (outcome,) = train_from_args(list(TINY_PAPER))
    assert outcome.ok and outcome.value["level"] == 7
    assert outcome.value["agent_steps"] >= 5 * 400 + 2 * 800  # every level ran to its (tiny) budget
    names = {p.name for p in (Path(outcome.output_dir) / "checkpoints").glob("*.zip")}
    assert {"level-1-formation-1.zip", "level-7-herding-2.zip", "final.zip"} <= names


# -- the ablation of issue 13, point 5 ---------------------------------------------------------------------
@functools.cache
def _flat_config(overrides: tuple[str, ...]) -> dict[str, object]:
    from herdctl.config.mapping import to_dict

    plan = plan_training(compose(["+experiment=paper", *overrides]))
    out: dict[str, object] = {}

    def walk(node: object, prefix: str) -> None:
        if isinstance(node, dict):
            for k, v in node.items():
                walk(v, f"{prefix}{k}.")
        else:
            out[prefix[:-1]] = node

    walk({"algo": to_dict(plan.algo), "env": to_dict(plan.env)}, "")
    walk({"level": {str(k): to_dict(t) for k, t in enumerate(plan.tasks)}}, "")
    return out


@pytest.mark.parametrize(
    ("ablation", "changed"),
    [
        ("box_spawn", {"env.world.env.scenario.drone_spawn"}),
        ("no_enclosure", {"level.5.reward.weights.enclosure", "level.6.reward.weights.enclosure"}),
        ("four_neighbours", {"reward.drone_drone.neighbours"}),
        ("per_drone_reward", {"reward.team_average"}),
        ("group_objective", {"env.world.env.cattle.group_objective.enabled"}),
        ("no_bonus", {"reward.weights.terminal"}),
        ("no_penalty", {"reward.weights.failure", "reward.weights.time_limit"}),
        ("no_entropy", {"algo.ent_coef"}),
        ("success_pays", {"reward.terminal.success_bonus"}),
        ("long_horizon", {"algo.gamma"}),
        ("critic_clocks", {"env.obs.critic_clocks"}),
    ],
)
def test_each_ablation_switches_its_suspect_and_nothing_else(ablation, changed):
    base, other = _flat_config(("+ablation=none",)), _flat_config((f"+ablation={ablation}",))
    diff = {k for k in base if base[k] != other[k]}
    # Reward keys appear in the run's task and in every level's: name them without the prefix.
    short = {
        k.split(".", 2)[2] if k.startswith("level.") and "reward.weights.enclosure" not in k else k
        for k in diff
    }
    short = {k.removeprefix("env.task.") for k in short}
    assert short == changed
