"""Reward functions against the paper's formulas (eq. 2-7), normalisation, weights and the terminal bonus."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

import herdctl.env.reward_model as reward_model
import herdctl.env.rewards as rewards
from herdctl.config.defaults import preset_config
from herdctl.config.schema import DronesConfig, ShieldConfig, WorldConfig
from herdctl.env import HerdingEnvConfig, HerdingEnvCore, RewardConfig, TaskConfig
from herdctl.env.config import RewardWeightsConfig, TerminalBonusConfig, paper_reward

# The reward tests fly the paper's world: no safety shield (the default config has one).
OFF = preset_config(ShieldConfig, "shield", "shield/off")
# The paper's reward with its section 4.1 weights alone: centroid 1.0, drone-drone 0.8, drone-cattle 0.6.
PAPER_TERMS = dataclasses.replace(
    paper_reward(), weights=RewardWeightsConfig.only(centroid=1.0, drone_drone=0.8, drone_cattle=0.6)
)

# -- eq. (2)-(3) ---------------------------------------------------------------------------------------------
A, B, C_, K, D_, R0, LAM = 1.5, 2.1, 3.3, 0.3, -1.0, 1.3, 0.8  # paper section 4.1


def _paper_near(r: float) -> float:
    return A * math.exp(-((r - D_) ** 2) / (2 * C_**2)) - B * math.exp(-(r**2) / (2 * K**2))


def test_drone_cattle_equals_eq2_at_sample_points():
    big_c = _paper_near(R0) / math.exp(-LAM * R0)  # eq. (3)
    for r in (0.0, 0.3, 0.75, 1.0, 1.3):
        assert rewards.drone_cattle_spacing(r) == pytest.approx(_paper_near(r), rel=1e-12)
    for r in (1.31, 2.0, 5.0, 12.0):
        assert rewards.drone_cattle_spacing(r) == pytest.approx(big_c * math.exp(-LAM * r), rel=1e-12)
    assert rewards.drone_cattle_continuity() == pytest.approx(big_c, rel=1e-12)


def test_drone_cattle_is_continuous_at_r0():
    eps = 1e-9
    below = rewards.drone_cattle_spacing(R0 - eps)
    above = rewards.drone_cattle_spacing(R0 + eps)
    assert abs(above - below) < 1e-8
    # Without eq. (3)'s C the two pieces would not meet: the far piece with C = 1 is far off.
    assert abs(math.exp(-LAM * R0) - _paper_near(R0)) > 0.5


def test_drone_cattle_shape_penalises_proximity_and_peaks_near_a_metre():
    r = np.linspace(0.0, 10.0, 10001)
    f = rewards.drone_cattle_spacing(r)
    assert f[0] == pytest.approx(_paper_near(0.0)) and f[0] < -0.6
    peak_r = r[np.argmax(f)]
    assert 0.7 < peak_r < 1.1
    assert 1.2 < f.max() < 1.3
    assert (np.diff(f[r > 1.3]) < 0).all()  # monotone attraction at long range


def test_drone_cattle_uses_its_parameters():
    r = np.linspace(0.0, 10.0, 10001)
    shifted = rewards.drone_cattle_spacing(r, k=0.6)
    assert r[np.argmax(shifted)] > r[np.argmax(rewards.drone_cattle_spacing(r))]


# -- eq. (4)-(7) ---------------------------------------------------------------------------------------------
# d*, sigma, r_coll, r_L: paper section 4.1; P_coll and r_max: the paper preset's (the authors' code).
def _paper_r(r: float, d=0.8, s=0.25, rc=0.3, p=1.0, rl=1.5, rmax=5.0) -> float:
    g = math.exp(-0.5 * ((r - d) / s) ** 2)
    c = -p * (1 - r / rc) if r < rc else 0.0
    lr = -(r - rl) / (rmax - rl) if r > rl else 0.0
    return g + c + lr


@pytest.mark.parametrize("r", [0.0, 0.1, 0.29, 0.3, 0.5, 0.8, 1.2, 1.5, 2.0, 4.0, 8.0])
def test_drone_drone_equals_eq4_at_sample_points(r):
    assert rewards.drone_drone_spacing(r) == pytest.approx(_paper_r(r), abs=1e-12)


def test_drone_drone_components():
    assert rewards.drone_drone_attraction(0.8) == pytest.approx(1.0)
    assert rewards.drone_drone_attraction(1.05) == pytest.approx(math.exp(-0.5))
    assert rewards.drone_drone_collision(0.0) == pytest.approx(-1.0)
    assert rewards.drone_drone_collision(0.15) == pytest.approx(-0.5)
    assert rewards.drone_drone_collision(0.3) == 0.0 and rewards.drone_drone_collision(2.0) == 0.0
    assert rewards.drone_drone_long_range(1.5) == 0.0 and rewards.drone_drone_long_range(0.2) == 0.0
    assert rewards.drone_drone_long_range(5.0) == pytest.approx(-1.0)
    assert rewards.drone_drone_collision(0.0, p_coll=3.0) == pytest.approx(-3.0)


def test_drone_drone_peaks_at_d_star():
    r = np.linspace(0.0, 10.0, 100001)
    assert r[np.argmax(rewards.drone_drone_spacing(r))] == pytest.approx(0.8, abs=1e-4)
    assert rewards.drone_drone_spacing(0.8) == pytest.approx(1.0)
    assert r[np.argmax(rewards.drone_drone_spacing(r, d_star=1.2))] == pytest.approx(1.2, abs=1e-4)
    # Within [-1, 1] up to r_max with the paper preset's P_coll = 1 and r_max = 5 m.
    inside = rewards.drone_drone_spacing(r[r <= 5.0])
    assert inside.min() >= -1.0 - 1e-12 and inside.max() <= 1.0 + 1e-12


# -- normalisation, centroid, terminal bonus -----------------------------------------------------------------
def test_normalisers_map_the_peaks_to_one():
    model = reward_model.RewardModel(RewardConfig(), max_centroid_change=0.1)
    assert model.drone_drone_peak == pytest.approx(1.0, abs=1e-9)
    grid = rewards.drone_cattle_spacing(np.linspace(0.0, 20.0, 200001))
    assert model.drone_cattle_peak == pytest.approx(grid.max(), rel=1e-9)
    p = RewardConfig().drone_cattle
    at_peak = np.array([[[np.linspace(0, 20, 200001)[np.argmax(grid)]]]])
    assert rewards.drone_cattle_term(at_peak, p, model.drone_cattle_peak)[0, 0] == pytest.approx(1.0)
    # Far beyond r_max the drone-drone term is clipped at -1.
    far = np.full((1, 1, 1), 30.0)
    term = rewards.drone_drone_term(far, np.ones((1, 1, 1), bool), RewardConfig().drone_drone, 1.0)
    assert term[0, 0] == -1.0


def test_drone_drone_term_averages_only_existing_neighbours():
    p = RewardConfig().drone_drone
    distance = np.array([[[0.8, 1.05, np.inf, np.inf]]])
    valid = np.isfinite(distance)
    term = rewards.drone_drone_term(distance, valid, p, 1.0)
    assert term[0, 0] == pytest.approx((1.0 + math.exp(-0.5)) / 2)


def test_centroid_progress_is_normalised_by_the_fastest_change():
    assert rewards.centroid_progress(9.9, 10.0, 0.1) == pytest.approx(1.0)
    assert rewards.centroid_progress(10.05, 10.0, 0.1) == pytest.approx(-0.5)
    assert rewards.centroid_progress(5.0, 10.0, 0.1) == 1.0  # clipped


def test_terminal_bonus_parts():
    p = TerminalBonusConfig()
    centroid, herding = rewards.terminal_bonus(np.array([0.5, 4.0]), np.array([1.0, 0.0]), p)
    assert centroid.tolist() == [p.reached_bonus, -1.5 * 4.0]
    assert herding.tolist() == [p.herded_all_bonus, p.herded_none_penalty]
    _, half = rewards.terminal_bonus(3.0, 0.5, p)
    assert half == pytest.approx(0.5 * p.herded_all_bonus)


def test_reward_model_is_pure():
    paper = paper_reward()
    reward = dataclasses.replace(paper, centroid=dataclasses.replace(paper.centroid, gain=1.0))
    model = reward_model.RewardModel(reward, max_centroid_change=0.05, max_drone_step=0.05)
    rng = np.random.default_rng(0)
    kwargs = dict(
        mask=np.ones((2, 3), bool),
        neighbour_distance=rng.uniform(0.1, 3.0, (2, 3, 4)),
        neighbour_valid=np.ones((2, 3, 4), bool),
        cow_distance=rng.uniform(0.1, 3.0, (2, 3, 16)),
        centroid_distance=np.array([4.0, 5.0]),
        previous_centroid_distance=np.array([4.02, 4.99]),
        bonus_centroid=np.zeros(2),
        bonus_herding=np.zeros(2),
        failed=np.zeros(2, bool),
    )
    first = model.compute(**kwargs)
    second = model.compute(**kwargs)
    for name in reward_model.TERM_NAMES:
        np.testing.assert_array_equal(first.terms[name], second.terms[name])
    assert first.terms["centroid"][0, 0] == pytest.approx(0.4)
    assert first.terms["centroid"][1, 0] == pytest.approx(-0.2)


# -- weights in the environment ------------------------------------------------------------------------------
def _scene_core() -> HerdingEnvCore:
    drones = DronesConfig(min=4, max=6)
    config = HerdingEnvConfig(
        world=WorldConfig(drones=drones, shield=OFF), task=TaskConfig(reward=PAPER_TERMS, drones=drones)
    )
    core = HerdingEnvCore(config, 1, seed=0)
    xy = np.zeros((1, 6, 2))
    xy[0, :4] = [(0.0, 0.0), (0.9, 0.0), (0.0, 1.1), (1.0, 1.0)]
    mask = np.zeros((1, 6), bool)
    mask[0, :4] = True
    cows = np.stack(np.meshgrid(np.arange(4.0), np.arange(4.0)), -1).reshape(1, 16, 2) + 3.0
    core.reset_scene(xy, mask, cows)
    return core


def test_total_is_the_weighted_sum_of_the_terms_and_follows_the_weights():
    core = _scene_core()
    action = np.zeros((1, 6, 2))
    action[0, :4] = [0.5, 0.5]
    result = core.step(action)
    weights = PAPER_TERMS.weights
    expected = (
        weights.centroid * result.terms["centroid"]
        + weights.drone_drone * result.terms["drone_drone"]
        + weights.drone_cattle * result.terms["drone_cattle"]
    )
    np.testing.assert_allclose(result.reward, expected, rtol=1e-6)
    assert (result.terms["centroid"][0, :4] > 0).all()  # moving towards the herd
    assert np.count_nonzero(result.terms["drone_drone"][0, :4]) == 4

    heavier = dataclasses.replace(weights, drone_drone=2.0, centroid=0.0)
    task = core.task
    core2 = _scene_core()
    core2.set_task(dataclasses.replace(task, reward=dataclasses.replace(task.reward, weights=heavier)))
    result2 = core2.step(action)
    np.testing.assert_array_equal(result2.terms["drone_drone"], result.terms["drone_drone"])
    np.testing.assert_allclose(
        result2.reward,
        2.0 * result.terms["drone_drone"] + weights.drone_cattle * result.terms["drone_cattle"],
        rtol=1e-6,
    )
    assert (result2.reward[0, 4:] == 0).all() and (result.reward[0, 4:] == 0).all()  # padded slots


# -- the ring preset (herdctl, docs/facts.md section 7) ----------------------------------------------------
def test_ring_radius_is_the_herd_edge_plus_the_standoff():
    cows = np.array([[[0.0, 0.0], [3.0, 0.0], [0.0, -1.0]]])  # farthest cow 3 m from the origin
    drones = np.array([[[5.0, 0.0], [0.0, 2.0]]])
    radius, distance = rewards.ring_radius(drones, cows, np.zeros((1, 2)), standoff=1.5)
    assert radius[0] == pytest.approx(4.5)
    np.testing.assert_allclose(distance[0], [5.0, 2.0])


def test_ring_spacing_is_the_polygon_side_and_tends_to_the_arc():
    assert rewards.ring_spacing(1.0, 4) == pytest.approx(math.sqrt(2.0))
    assert rewards.ring_spacing(2.0, 6) == pytest.approx(2.0)  # a hexagon's side is its radius
    assert rewards.ring_spacing(3.0, 1) == 0.0
    arc = 2 * math.pi * 5.0 / 100  # docs/facts.md section 7's 2 pi R / N
    assert rewards.ring_spacing(5.0, 100) == pytest.approx(arc, rel=1e-3)
    np.testing.assert_allclose(
        rewards.ring_spacing(np.array([1.0, 1.0]), np.array([3, 12])),
        [math.sqrt(3.0), 2 * math.sin(math.pi / 12)],
    )


def test_ring_and_proximity_terms_peak_and_bound():
    radius = np.array([4.0])
    term = rewards.ring_term(np.array([[4.0, 5.5, 2.5, 10.0]]), radius, scale=1.5)
    np.testing.assert_allclose(term[0], [1.0, math.exp(-1.0), math.exp(-1.0), math.exp(-4.0)])
    prox = rewards.proximity_term(np.array([0.0, 0.5, 1.0, 3.0, np.inf]), safety_distance=1.0)
    np.testing.assert_allclose(prox, [-1.0, -0.25, 0.0, 0.0, 0.0])


def test_ring_spacing_term_scores_only_the_nearest_existing_neighbours():
    d_star = np.array([2.0])
    distance = np.array([[[2.0, 2.0, 0.5, 9.0], [2.0, np.inf, np.inf, np.inf]]])
    valid = np.array([[[True, True, True, True], [True, False, False, False]]])
    term = rewards.ring_spacing_term(distance, valid, d_star, sigma=0.25, neighbours=2)
    np.testing.assert_allclose(term[0], [1.0, 1.0])  # the third-nearest, too close, is not scored
    off = rewards.ring_spacing_term(distance * 1.25, valid, d_star, sigma=0.25, neighbours=2)
    np.testing.assert_allclose(off[0], [math.exp(-0.5), math.exp(-0.5)])  # one sigma off


def _ring_config(**weights: float) -> RewardConfig:
    """The ring preset's parameters with only ``weights`` on."""
    return dataclasses.replace(RewardConfig(), weights=RewardWeightsConfig.only(**weights))


def _polygon_core(config: RewardConfig, n: int, radius: float) -> HerdingEnvCore:
    """One world: ``n`` drones on a regular polygon of ``radius`` around a 4 x 4 herd centred at 0."""
    drones = DronesConfig(min=n, max=8)
    world = WorldConfig(drones=drones, shield=OFF)
    env = HerdingEnvConfig(world=world, task=TaskConfig(reward=config, drones=drones))
    core = HerdingEnvCore(env, 1, seed=0)
    angle = 2 * np.pi * np.arange(8) / n
    xy = (radius * np.stack((np.cos(angle), np.sin(angle)), -1))[None]
    mask = (np.arange(8) < n)[None]
    cows = np.stack(np.meshgrid(np.arange(4.0), np.arange(4.0)), -1).reshape(1, 16, 2) - 1.5
    core.reset_scene(xy, mask, cows)
    return core


def test_a_drone_ring_at_the_standoff_scores_the_ring_terms_fully():
    herd_radius = math.hypot(1.5, 1.5)
    config = _ring_config(ring=1.0, ring_spacing=0.5, enclosure=2.0, proximity=2.0)
    core = _polygon_core(config, 6, herd_radius + config.ring.standoff)
    result = core.step(np.zeros((1, 8, 2)))  # one step at rest: the herd barely moves
    terms, m = result.terms, result.mask[0]
    np.testing.assert_allclose(terms["ring"][0, m], 1.0, atol=2e-3)
    np.testing.assert_allclose(terms["ring_spacing"][0, m], 1.0, atol=2e-3)
    np.testing.assert_allclose(terms["enclosure"][0, m], 1.0)
    np.testing.assert_array_equal(terms["proximity"][0, m], 0.0)
    assert (terms["ring"][0, ~m] == 0).all() and (result.reward[0, ~m] == 0).all()
    expected = terms["ring"] + 0.5 * terms["ring_spacing"] + 2.0 * terms["enclosure"]
    np.testing.assert_allclose(result.reward, expected, rtol=1e-6)
    w = core.world
    d_star = core.reward_model.desired_spacing(w.drone_pos, w.cattle_pos, w.drone_mask)
    assert d_star[0] == pytest.approx(herd_radius + config.ring.standoff, rel=1e-3)  # hexagon: side = R


def test_a_one_sided_cluster_scores_worse_than_the_ring():
    """docs/facts.md section 7's failure: drones bunched on one side collect the paper's terms; not these."""
    config = _ring_config(ring=1.0, ring_spacing=0.5, enclosure=2.0, proximity=2.0)
    ring = _polygon_core(config, 6, 3.1).step(np.zeros((1, 8, 2)))
    core = _polygon_core(config, 6, 3.1)
    xy = np.zeros((1, 8, 2))
    xy[0, :6] = [(3.1, -1.0), (3.1, 0.0), (3.1, 1.0), (4.1, -1.0), (4.1, 0.0), (4.1, 1.0)]
    core.reset_scene(xy, core.world.drone_mask.copy(), core.world.cattle_pos.copy())
    cluster = core.step(np.zeros((1, 8, 2)))
    assert cluster.reward[cluster.mask].mean() < 0.5 * ring.reward[ring.mask].mean()
    assert (cluster.terms["enclosure"][cluster.mask] == 0).all()


def test_proximity_penalises_near_misses_before_they_collide():
    config = _ring_config(proximity=1.0)
    core = _polygon_core(config, 4, 3.0)
    xy = core.world.drone_pos.copy()
    xy[0, 1] = xy[0, 0] + [0.0, 0.5]  # 0.5 m apart: within the safety distance, beyond a collision
    core.reset_scene(xy, core.world.drone_mask.copy(), core.world.cattle_pos.copy())
    result = core.step(np.zeros((1, 8, 2)))
    assert not result.terminated[0]
    expected = -((1.0 - 0.5 / config.ring.safety_distance) ** 2)
    assert result.terms["proximity"][0, 0] == pytest.approx(expected, abs=0.02)
    assert result.terms["proximity"][0, 2] == 0.0


def test_paper_preset_leaves_the_ring_terms_out():
    model = reward_model.RewardModel(paper_reward(), max_centroid_change=0.05, max_drone_step=0.05)
    assert not model.uses_ring and not model.needs_enclosure
    d = model.desired_spacing(np.zeros((2, 4, 2)), np.ones((2, 16, 2)), np.ones((2, 4), bool))
    np.testing.assert_array_equal(d, [0.8, 0.8])


def test_ring_preset_keeps_the_papers_spacing_constants():
    from herdctl.config.hydra import compose
    from herdctl.env.config import env_config

    task = env_config(compose(["reward=ring"])).task
    assert task.reward.weights.ring > 0 and task.reward.weights.enclosure > 0
    assert task.reward.weights.drone_drone == 0.0 and task.reward.weights.failure > 0
    paper = env_config(compose(["+experiment=paper"])).task.reward
    assert task.reward.drone_cattle == paper.drone_cattle  # eq. (2)'s section 4.1 constants in both


def test_alive_pays_every_flying_drone_so_a_failure_forfeits_the_rest():
    config = _ring_config(alive=1.0)
    core = _polygon_core(config, 5, 3.0)
    result = core.step(np.zeros((1, 8, 2)))
    np.testing.assert_array_equal(result.terms["alive"][0], [1, 1, 1, 1, 1, 0, 0, 0])
    np.testing.assert_allclose(result.reward[0], result.terms["alive"][0])
    assert (
        "alive" in reward_model.TERM_NAMES
        and reward_model.RewardModel(paper_reward(), max_centroid_change=0.05, max_drone_step=0.05).weights[
            "alive"
        ]
        == 0.0
    )  # the paper has none
