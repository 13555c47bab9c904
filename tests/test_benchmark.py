"""Benchmarks: the definition, the cell statistics, the smoke benchmark end to end, its results store."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import pytest

from herdctl.benchmark import config as bconfig
from herdctl.benchmark import plan as bplan
from herdctl.benchmark import results as bresults
from herdctl.benchmark import runner as brunner
from herdctl.benchmark.stats import aggregate_iqm, cell_stats, interval, paired_gap
from herdctl.cli import main
from herdctl.errors import ConfigError
from herdctl.report.plots import shade
from herdctl.tracking.palette import controller_colour, rgba

REPO = Path(__file__).resolve().parent.parent


def _definition(**changes):
    data = {
        "seeds": [0, 1],
        "setups": {"smoke": ["+experiment=smoke"]},
        "baselines": {"cbf": ["controller=cbf"]},
        "conditions": {
            "herd": {"still": [], "fast": ["env.cattle.max_speed=0.4"]},
            "shield": {"a": [], "b": []},
        },
    }
    data.update(changes)
    return bconfig.benchmark_config(data, "t")


# -- the definition ------------------------------------------------------------------------------------
def test_every_condition_is_one_level_of_every_axis():
    config = _definition()
    names = config.condition_names()
    assert names == [
        {"herd": "still", "shield": "a"},
        {"herd": "still", "shield": "b"},
        {"herd": "fast", "shield": "a"},
        {"herd": "fast", "shield": "b"},
    ]
    assert config.condition_overrides({"herd": "fast", "shield": "a"}) == ["env.cattle.max_speed=0.4"]
    assert bconfig.condition_key(names[2]) == "herd-fast_shield-a"
    assert config.headline_condition == {"herd": "still", "shield": "a"}


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"seeds": [0, 0]}, "distinct seeds"),
        ({"setups": {}, "baselines": {}}, "at least one entry"),
        ({"baselines": {"cbf": ["eval.episodes=3"]}}, "controller=<name>"),
        ({"setups": {"x": ["seed=3"]}}, "set by the benchmark itself"),
        ({"setups": {"x": ["nonsense"]}}, "not of the form key=value"),
        ({"headline": {"weather": "rain"}}, "no such condition axis"),
        ({"headline": {"herd": "rain"}}, "allowed still, fast"),
        ({"agent_steps": 0}, "agent_steps"),
        ({"epochs": 3}, "unknown key epochs"),
        ({"setups": {"a/b": []}}, "not allowed"),
        ({"compare_with": "strombom"}, "compare_with='strombom' is not a baseline: allowed cbf"),
    ],
)
def test_a_bad_definition_is_refused_by_name(changes, message):
    with pytest.raises(ConfigError, match=message):
        _definition(**changes)


def test_an_unknown_benchmark_lists_the_known_ones():
    with pytest.raises(ConfigError, match=r"benchmark 'nope' is unknown: allowed .*smoke"):
        bconfig.load_benchmark("nope")


def test_every_shipped_benchmark_is_valid_and_plans():
    conf = REPO / "conf"
    names = bconfig.available(conf)
    assert "smoke" in names
    for name in names:
        config = bconfig.load_benchmark(name, conf)
        plan = bplan.plan_benchmark(config, Path("/nonexistent"))
        conditions = len(config.condition_names())
        assert len(plan.train) == len(config.setups) * len(config.seeds)
        assert len(plan.evals) == (len(plan.train) + len(config.baselines)) * conditions


def test_equal_budgets_whatever_each_curriculum_sums_to():
    config = _definition(
        agent_steps=50_000, setups={"smoke": ["+experiment=smoke"], "paper": ["+experiment=paper"]}
    )
    plan = bplan.plan_benchmark(config, Path("/nonexistent"))
    for name, overrides in config.setups.items():
        total = bplan._curriculum_budget(
            [*overrides, f"curriculum.budget_scale={plan.budget_scales[name]!r}"]
        )
        assert total == pytest.approx(50_000, rel=1e-3), name
    assert plan.budget_scales["smoke"] != plan.budget_scales["paper"]
    with pytest.raises(ConfigError, match="agent_steps sets every setup's curriculum.budget_scale"):
        bplan.plan_benchmark(_definition(agent_steps=10, train_overrides=["curriculum.budget_scale=2"]))


# -- statistics ----------------------------------------------------------------------------------------
def _rows(scores, collided=()):
    return [
        {
            "episode": str(e),
            "final_effectiveness": str(s),
            "collided": str(e in collided),
            "first_nonzero_step": "10" if s > 0 else "-1",
            "peak_step": "30" if s > 0 else "-1",
            "unsafe_drone_steps": "1" if e in collided else "0",
            "unsafe_cow_steps": "0",
        }
        for e, s in enumerate(scores)
    ]


def test_seed_intervals_contain_the_mean_and_vanish_when_seeds_agree():
    rng = np.random.default_rng(0)
    scores = rng.uniform(0, 100, size=(3, 50))
    est, over = interval(scores)
    assert over == "training seeds"
    assert est.low <= est.value <= est.high and est.high - est.low > 0
    assert est.value == pytest.approx(scores.mean())
    same, _ = interval(np.repeat(scores[:1], 3, axis=0))
    assert same.low == pytest.approx(same.value) and same.high == pytest.approx(same.value)
    again, _ = interval(scores)
    assert again == est  # the bootstrap is seeded: the same scores, the same bounds


def test_the_iqm_is_rliables_to_the_bit():
    """herdctl's IQM skips scipy's argument handling; its value must be rliable's, ties and NaN included."""
    from rliable import metrics

    rng = np.random.default_rng(1)
    for k in range(400):
        scores = rng.uniform(0, 100, size=(int(rng.integers(1, 5)), int(rng.integers(1, 110))))
        if k % 2:
            scores = np.round(scores / 25) * 25  # ties, as scores at 0 and 100 % give
        assert aggregate_iqm(scores) == metrics.aggregate_iqm(scores)
    assert np.isnan(aggregate_iqm(np.array([[1.0, np.nan, 3.0]])))
    est, _ = interval(rng.uniform(0, 100, size=(3, 40)), metric="iqm")
    assert est.low <= est.value <= est.high


def test_a_baseline_interval_is_over_scenarios():
    est, over = interval(np.array([[0.0, 100.0] * 20]))
    assert over == "scenarios"
    assert est.value == pytest.approx(50.0) and est.low < 50.0 < est.high


def test_cell_stats_count_what_the_rows_say():
    stats = cell_stats([_rows([100, 0, 50], collided=(1,)), _rows([100, 100, 0])], dt=0.5)
    assert stats.runs == 2 and stats.episodes == 3
    assert stats.effectiveness.value == pytest.approx(350 / 6)
    assert stats.per_run_mean == pytest.approx((50.0, 200 / 3))
    assert stats.collisions == 1 and stats.collisions_per_run == 0.5
    assert stats.unsafe_drone_episodes == 1 and stats.unsafe_cow_episodes == 0
    assert stats.first_nonzero_s == pytest.approx(5.0) and stats.peak_step == pytest.approx(30.0)


def test_cells_whose_runs_played_other_scenarios_are_refused():
    other = _rows([1, 2, 3])
    other[0]["episode"] = "7"
    with pytest.raises(ValueError, match="different scenarios"):
        cell_stats([_rows([1, 2, 3]), other], dt=0.1)
    with pytest.raises(ValueError, match="different numbers of episodes"):
        cell_stats([_rows([1, 2, 3]), _rows([1, 2])], dt=0.1)


def test_a_paired_gap_says_where_the_learned_setup_is_behind_and_by_how_much():
    # scenario 0: both seeds 100 against 50 (ahead); 1: 0 and 50 (mean 25) against 100 (behind by 75, seed 0
    # collided); 2: level at 50; 3: 40 and 60 (mean 50) against 60 (behind by 10)
    learned = [_rows([100, 0, 50, 40], collided=(1,)), _rows([100, 50, 50, 60])]
    gap = paired_gap(learned, _rows([50, 100, 50, 60]))
    assert (gap.behind, gap.level, gap.ahead) == (2, 1, 1)
    assert gap.difference.value == pytest.approx((50 - 75 + 0 - 10) / 4)
    assert gap.difference.low <= gap.difference.value <= gap.difference.high
    assert [(w.episode, w.learned, w.reference, w.collided) for w in gap.worst] == [
        (1, 25.0, 100.0, 1),
        (3, 50.0, 60.0, 0),
    ]
    assert (gap.behind_collided, gap.behind_episodes) == (1, 4)
    assert len(paired_gap(learned, _rows([50, 100, 50, 60]), worst=1).worst) == 1
    with pytest.raises(ValueError, match="different scenarios"):
        paired_gap(learned, _rows([1, 2, 3]))


# -- the smoke benchmark, every step ---------------------------------------------------------------------
@pytest.fixture(scope="module")
def smoke(tmp_path_factory):
    root = tmp_path_factory.mktemp("bench")
    config = bconfig.load_benchmark("smoke")
    out = brunner.run_benchmark(
        config, root / "runs", root / "results", argv=["herdctl", "benchmark", "smoke"]
    )
    return config, root, out


def test_smoke_benchmark_writes_every_result_with_its_provenance(smoke):
    config, root, out = smoke
    for name in ("summary.json", "summary.csv", "table.md", "headline.md", "aggregate.png"):
        assert (out / name).is_file() and (out / name).stat().st_size > 0, name
    summary = json.loads((out / "summary.json").read_text())
    prov = summary["provenance"]
    assert len(prov["git_revision"]) == 40 and prov["command"] == ["herdctl", "benchmark", "smoke"]
    assert prov["machine"]["cores"] >= 1 and prov["definition"]["name"] == "smoke"
    assert [r["seed"] for r in prov["training_runs"]] == [0, 1]
    assert all(r["status"] == "completed" and r["agent_steps"] > 0 for r in prov["training_runs"])
    # the budget: each run trained about agent_steps (the last rollout of a level may overshoot)
    assert all(
        0.9 * config.agent_steps <= r["agent_steps"] <= 2 * config.agent_steps for r in prov["training_runs"]
    )
    assert set(summary["configs"]["setups"]) == {"smoke"}
    counts = 2  # eval.drone_counts=[4,8]
    cells = summary["cells"]
    assert len(cells) == len(config.controllers) * len(config.condition_names()) * counts
    for cell in cells:
        s = cell["stats"]
        assert s["runs"] == (2 if cell["learned"] else 1) and s["episodes"] == 3
        e = s["effectiveness"]
        assert e["low"] <= e["value"] <= e["high"]
    with open(out / "summary.csv", newline="") as fh:
        assert len(list(csv.DictReader(fh))) == len(cells)
    # the evaluations' revisions are recorded beside the training runs', and both name this checkout
    assert prov["evaluation_revisions"] and all(
        r.split("+")[0] in {t["git_revision"] for t in prov["training_runs"]}
        for r in prov["evaluation_revisions"]
    )
    # how long it ran, from the run folders: the whole spans its training and its evaluations
    spans = prov["timeline"]
    assert 0 < spans["training"]["seconds"] <= spans["whole"]["seconds"]
    assert 0 < spans["evaluations"]["seconds"] <= spans["whole"]["seconds"]
    assert spans["whole"]["started"] == spans["training"]["started"]
    assert "from first start to last end (training " in (out / "headline.md").read_text()
    # the learned setup against the CBF herder: every condition and drone count, on all 3 scenarios
    gaps = summary["comparisons"]
    assert len(gaps) == len(config.setups) * len(config.condition_names()) * counts
    for c in gaps:
        g = c["gap"]
        assert c["reference"] == "cbf" and g["behind"] + g["level"] + g["ahead"] == 3
        assert g["behind_episodes"] == 2 * g["behind"] and len(g["worst"]) == min(3, g["behind"])
    assert "Against `cbf` on the same scenarios" in (out / "headline.md").read_text()
    table = (out / "table.md").read_text()
    assert table.count("| setup | drones | learned - cbf |") == len(config.condition_names())
    assert "## herd still" in table and "## herd fast" in table and prov["git_revision"][:12] in table
    # the fast herd's evaluations ran with the override, the still herd's without
    fast = summary["configs"]["evaluations"][str(root / "runs" / "smoke" / "eval" / "cbf" / "herd-fast")]
    assert fast["config"]["env"]["cattle"]["max_speed"] == 0.4
    # each row's estimate is drawn in the report's palette (its interval bar in the same colour, paler)
    pixels = plt.imread(out / "aggregate.png")[..., :3].reshape(-1, 3)
    for name, colour in bresults.aggregate_colours(config).items():
        assert (np.abs(pixels - np.array(rgba(colour)[:3])).max(axis=1) < 3 / 255).any(), (name, colour)


def test_aggregate_colours_give_learned_setups_the_policys_hue_and_baselines_their_own() -> None:
    config = bconfig.load_benchmark("paper_table")
    colour = bresults.aggregate_colours(config)
    assert colour["ring"] == controller_colour("rl") and colour["cbf"] == controller_colour("cbf")
    assert colour["paper"] not in (colour["ring"], colour["cbf"])  # the second setup: a shade of the first
    assert colour["paper"] == shade(controller_colour("rl"), 1)
    assert len(set(colour.values())) == len(colour)


def test_running_a_finished_benchmark_again_trains_and_evaluates_nothing(smoke, monkeypatch):
    config, root, out = smoke
    before = (out / "summary.json").stat().st_mtime_ns

    def refuse(*args, **kwargs):
        raise AssertionError("a finished step ran again")

    monkeypatch.setattr("herdctl.train.launch.train_from_args", refuse)
    monkeypatch.setattr(brunner, "_evaluate", refuse)
    brunner.run_benchmark(config, root / "runs", root / "results")
    assert (out / "summary.json").stat().st_mtime_ns > before  # the results are rewritten from the folders


def test_an_unfinished_evaluation_is_run_again(smoke):
    config, root, _ = smoke
    plan = bplan.plan_benchmark(config, root / "runs")
    victim = plan.evals[0]
    (victim.folder / "episodes.csv").unlink()
    ran = []
    brunner.run_evaluations(plan, runner=lambda args: ran.append(tuple(args)) or "x")
    assert ran == [victim.args]


def test_the_readme_copy_is_published_and_checked(smoke, tmp_path):
    _, _, out = smoke
    results = out.parent
    readme = tmp_path / "README.md"
    readme.write_text("# x\n\n<!-- benchmark:smoke -->\nold table\n<!-- /benchmark:smoke -->\n\nafter\n")
    assert bresults.readme_differences(readme, results) != []
    assert bresults.publish("smoke", readme, results) is True
    assert bresults.readme_differences(readme, results) == []
    assert readme.read_text().endswith("<!-- /benchmark:smoke -->\n\nafter\n")
    assert bresults.publish("smoke", readme, results) is False
    readme.write_text(readme.read_text().replace("| 4 |", "| 5 |"))
    assert "differs" in bresults.readme_differences(readme, results)[0]


def test_the_repository_readme_shows_only_stored_results():
    """Every benchmark table in README.md is the one in results/<name>/headline.md, unchanged."""
    assert bresults.readme_differences(REPO / "README.md", REPO / "results") == []


def test_cli_lists_runs_and_refuses(capsys, tmp_path):
    assert main(["benchmark"]) == 0
    assert "smoke" in capsys.readouterr().out.split()
    assert main(["benchmark", "nope"]) == 2
    assert "benchmark 'nope' is unknown" in capsys.readouterr().err
    code = main(["benchmark", "smoke", "--results-only", "--root", str(tmp_path / "none")])
    assert code == 2
    assert "evaluations are missing" in capsys.readouterr().err
    # publishing alone copies the stored table and runs nothing: with none stored it says so at once
    code = main(
        ["benchmark", "smoke", "--publish", "--root", str(tmp_path / "none"), "--results", str(tmp_path)]
    )
    assert code == 2
    assert "headline.md does not exist: run herdctl benchmark smoke first" in capsys.readouterr().err
    assert not (tmp_path / "none").exists()


def test_intervals_leave_numpy_global_stream_alone():
    np.random.seed(123)  # noqa: NPY002 (the legacy global stream is what is checked)
    expected = np.random.random(3)  # noqa: NPY002
    np.random.seed(123)  # noqa: NPY002
    interval(np.random.default_rng(1).uniform(0, 100, size=(3, 20)))
    assert np.array_equal(np.random.random(3), expected)  # noqa: NPY002
