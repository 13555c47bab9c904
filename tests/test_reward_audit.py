"""benchmarks/reward_audit.py: a level's episodes played through the trainer's own environment and reward,
summed per term and per ending, on a tiny paper config (2 worlds, episodes of under a second)."""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))

import reward_audit  # noqa: E402

from herdctl.env.terminations import ENDINGS  # noqa: E402

# The paper preset with tiny networks and worlds; level 1's 40 s episodes scaled to 0.8 s (48 steps).
TINY = (
    "+experiment=paper",
    "algo.n_worlds=2",
    "algo.n_steps=16",
    "algo.batch_size=64",
    "algo.n_epochs=1",
    "algo.actor_net=[16,16]",
    "algo.critic_net=[16,16]",
    "curriculum.episode_scale=0.02",
)


def _play(overrides=TINY, level: str = "1", policy: str = "init", episodes: int = 6):
    plan, index = reward_audit.audit_plan(list(overrides), level)
    actor = reward_audit.make_actor(plan, policy)
    return plan, reward_audit.play(plan, index, actor, episodes)


@pytest.fixture(scope="module")
def played():
    return _play()


def test_every_episode_is_kept_once_and_each_ending_counted(played) -> None:
    plan, episodes = played
    assert len(episodes) == 6
    # the first episodes by start: world w's e-th episode counts if e * worlds + w < 6
    assert sorted((e.index, e.world) for e in episodes) == [(e, w) for e in range(3) for w in range(2)]
    groups = reward_audit.by_ending(episodes)
    assert sum(len(g) for name, g in groups.items() if name != "all") == len(groups["all"]) == 6
    assert all(e.ending in ENDINGS for e in episodes)
    assert all(1 <= e.steps <= 48 for e in episodes)


def test_the_weighted_terms_add_up_to_the_return(played) -> None:
    plan, episodes = played
    for e in episodes:
        # the environment's float32 rewards against float64 term sums
        assert sum(e.terms.values()) == pytest.approx(e.mean_return, abs=1e-3 * max(1.0, abs(e.mean_return)))
    # the terms are those the level weights: level 1 pays spacing and the ending's penalty or bonus
    names = set().union(*(e.terms for e in episodes))
    assert "drone_drone" in names and "centroid" not in names
    ended = [e for e in episodes if e.ending in ("collision", "time_limit")]
    for e in ended:  # -50 on the last step (reward.weights.failure, time_limit)
        key = "failure" if e.ending == "collision" else "time_limit"
        assert e.terms[key] == pytest.approx(-50.0)


def test_discounting_at_gamma_1_is_the_undiscounted_return_and_below_1_differs() -> None:
    _, undiscounted = _play((*TINY, "algo.gamma=1.0"), episodes=4)
    for e in undiscounted:
        np.testing.assert_allclose(e.discounted, e.returns, rtol=1e-9, atol=1e-9)
    _, discounted = _play((*TINY, "algo.gamma=0.9"), episodes=4)
    # the same episodes (same seed, policy and scenarios), now discounted: the -50 of a long one shrinks
    for a, b in zip(undiscounted, discounted, strict=True):
        assert (a.ending, a.steps) == (b.ending, b.steps)
        np.testing.assert_allclose(a.returns, b.returns, rtol=1e-9)
    long = [b for b in discounted if b.steps > 10]
    assert long and all(abs(b.mean_discounted - b.mean_return) > 1.0 for b in long)


def test_tables_print_every_ending_and_a_markdown_form(played, capsys) -> None:
    plan, episodes = played
    items = reward_audit.tables(episodes, plan.env.world.env.dt, plan.algo.gamma, "tiny")
    returns = items[0]
    assert [row[0] for row in returns.rows] == [*reward_audit.by_ending(episodes)]
    assert returns.rows[-1][1].startswith("6 (100 %)")
    reward_audit.print_tables(items, markdown=True)
    out = capsys.readouterr().out
    assert out.count("**tiny:") == len(items) and "| ending |" in out


def test_interval_is_a_normal_95_percent_interval() -> None:
    mean, lo, hi = reward_audit.interval([1.0, 2.0, 3.0, 4.0])
    half = 1.96 * np.std([1.0, 2.0, 3.0, 4.0], ddof=1) / 2
    assert (mean, lo, hi) == pytest.approx((2.5, 2.5 - half, 2.5 + half))
    assert reward_audit.interval([5.0]) == (5.0, 5.0, 5.0)


@pytest.mark.parametrize(
    ("args", "says"),
    [
        (["--level", "9"], "--level '9' is not a level of this curriculum: allowed 1..7"),
        (["--level", "0"], "--level '0' is not a level of this curriculum"),
        (["--policy", "no/such/checkpoint.zip"], "no such checkpoint file; allowed init, random, cbf"),
        (["--episodes", "0"], "--episodes 0 is out of range"),
        (["reward.weights.nonsense=1"], "nonsense"),
    ],
)
def test_bad_input_is_one_line_and_exit_2(args, says, capsys) -> None:
    overrides = [a for a in args if "=" in a and not a.startswith("--")]
    flags = [a for a in args if a not in overrides]
    code = reward_audit.main([*TINY, *overrides, *flags])
    err = capsys.readouterr().err
    assert code == 2
    assert err.startswith("error: ") and says in err and err.count("\n") == 1


def test_a_checkpoint_is_audited_under_its_config_and_refused_under_another(tmp_path, capsys) -> None:
    from herdctl.train.launch import train_from_args

    run = tmp_path / "run"
    train_from_args(
        [
            *TINY,
            "curriculum.stop_level=0",
            "curriculum.budget_scale=0.00005",  # 400 agent-steps: 3 PPO updates
            "train.eval.every=0",
            "algo.torch_threads=1",
            "train.display=plain",
            f"hydra.run.dir={run}",
        ]
    )
    checkpoint = run / "checkpoints" / "level-1-formation-1.zip"
    assert checkpoint.is_file()
    plan, episodes = _play(policy=str(checkpoint), episodes=2)
    assert len(episodes) == 2 and all(e.value_start is not None for e in episodes)
    _, fresh = _play(episodes=2)
    assert [e.value_start for e in episodes] != [e.value_start for e in fresh]  # the trained critic's
    # networks of another size: refused with the checker's one line
    other = [o for o in TINY if not o.startswith("algo.actor_net=")]  # the preset's [128, 128]
    code = reward_audit.main([*other, "--policy", str(checkpoint)])
    err = capsys.readouterr().err
    assert code == 2 and err.startswith("error: checkpoint ") and err.count("\n") == 1
    assert "algo.actor_net=[128, 128]" in err and not math.isnan(episodes[0].mean_return)
