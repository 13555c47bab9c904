"""benchmarks/ablation_summary.py and eval_table.py: stored-result tables from real run and eval folders."""

from __future__ import annotations

import json
import math
import shutil
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))

import ablation_summary  # noqa: E402

from herdctl.tracking import McapLogReader, McapLogWriter, flatten_metrics  # noqa: E402


def _points(run: Path) -> list[dict]:
    log = run / "logs" / "train.mcap"
    return [flatten_metrics(m.data) for m in McapLogReader(log).iter_messages("/train/metrics")]


def test_every_trained_level_gets_a_row_over_its_own_agent_steps(tiny_run) -> None:
    run = Path(tiny_run.output_dir)
    points = _points(run)
    levels = ablation_summary.trained_levels(run)
    assert levels == sorted({int(p["level"]) for p in points}) and len(levels) > 1
    for level in levels:
        row = ablation_summary.summarise_run(run, level)
        own = [p for p in points if p["level"] == level]
        before = [int(p["agent_steps"]) for p in points if p["level"] < level]
        assert row["level"] == level and row["level_name"] == own[0]["level_name"]
        # the level's agent-steps are counted from the end of the level before it, not from the run's start
        assert row["agent_steps"] == max(int(p["agent_steps"]) for p in own) - max(before, default=0)
        assert row["first_episodes"] == int(own[0]["episodes"])
        start, end = max(before, default=0), max(int(p["agent_steps"]) for p in own)
        last_quarter = [p for p in own if int(p["agent_steps"]) - start > 0.75 * (end - start)]
        assert row["last_episodes"] == sum(int(p["episodes"]) for p in last_quarter)
        # the entropy of the level's own last update, not the run's last (a later level's)
        assert row["last_entropy"] == -own[-1]["loss/entropy_loss"]
    assert len({ablation_summary.summarise_run(run, n)["last_entropy"] for n in levels}) > 1


def test_the_last_quarters_means_weigh_each_window_by_its_episodes_and_skip_nulls(tiny_run, tmp_path) -> None:
    run = Path(tiny_run.output_dir)
    points = _points(run)
    level = ablation_summary.trained_levels(run)[-1]  # the longest level: several windows in its last quarter
    own = [i for i, p in enumerate(points) if p["level"] == level]
    start = max(int(p["agent_steps"]) for p in points if p["level"] < level)
    end = max(int(points[i]["agent_steps"]) for i in own)
    last = [i for i in own if int(points[i]["agent_steps"]) - start > 0.75 * (end - start)]
    assert len(last) > 2
    # a written copy of the run whose last quarter's windows carry known means, one of them null
    edited = tmp_path / "edited"
    shutil.copytree(run, edited)
    (edited / "logs" / "train.mcap").unlink()
    for k, i in enumerate(last):
        points[i] = {**points[i], "episodes": k + 1, "effectiveness": 10.0 * (k + 1), "episode_seconds": 2.0}
    points[last[0]]["episode_seconds"] = None
    with McapLogWriter(edited / "logs" / "train.mcap") as log:
        for t, point in enumerate(points):
            log.write_metrics("/train/metrics", point, float(t))
    row = ablation_summary.summarise_run(edited, level)
    weights = [k + 1 for k in range(len(last))]
    assert row["last_effectiveness"] == pytest.approx(sum(10.0 * w * w for w in weights) / sum(weights))
    # the null window counts for the episodes and endings, not for the mean it does not report
    assert row["last_seconds"] == pytest.approx(2.0) and row["last_episodes"] == sum(weights)
    # a log from before the metric existed reads as "-" in the table, not as 0
    for point in points:
        point.pop("episode_seconds", None)
    (edited / "logs" / "train.mcap").unlink()
    with McapLogWriter(edited / "logs" / "train.mcap") as log:
        for t, point in enumerate(points):
            log.write_metrics("/train/metrics", point, float(t))
    assert math.isnan(ablation_summary.summarise_run(edited, level)["last_seconds"])


def test_level_all_prints_one_row_per_level_and_a_bad_level_is_refused(tiny_run, capsys) -> None:
    run = Path(tiny_run.output_dir)
    assert ablation_summary.main([str(run), "--markdown", "--level", "all"]) == 0
    table = capsys.readouterr().out.strip().splitlines()
    names = {int(p["level"]): p["level_name"] for p in _points(run)}
    assert [line.split("|")[1].strip() for line in table[2:]] == [f"{n} {names[n]}" for n in sorted(names)]
    assert ablation_summary.main([str(run), "--level", "0"]) == 2
    assert "--level '0' is not allowed: a level number >= 1, or 'all'" in capsys.readouterr().err


def test_a_resumed_run_reads_every_attempt_and_counts_replayed_rollouts_once(tiny_run, tmp_path) -> None:
    """Split one run's log as a resume splits it: attempt 2 replays attempt 1's last two rollouts."""
    run = Path(tiny_run.output_dir)
    points = _points(run)
    resumed = tmp_path / "resumed"
    shutil.copytree(run, resumed)
    (resumed / "logs" / "train.mcap").unlink()
    k = len(points) // 2
    for name, part in (("train.mcap", points[: k + 2]), ("train-2.mcap", points[k:])):
        with McapLogWriter(resumed / "logs" / name) as log:
            for i, point in enumerate(part):
                log.write_metrics("/train/metrics", point, float(i))
    assert ablation_summary.metric_points(resumed) == points
    levels = ablation_summary.trained_levels(run)
    assert ablation_summary.trained_levels(resumed) == levels
    for level in levels:
        row = ablation_summary.summarise_run(resumed, level)
        whole = ablation_summary.summarise_run(run, level)
        # as JSON, where NaN (a window with no episodes) equals NaN
        assert json.dumps({**row, "path": ""}) == json.dumps({**whole, "path": ""})
    # attempt 1 alone (what the script read before) misses the rest of the run: the check above can fail
    (resumed / "logs" / "train-2.mcap").unlink()
    assert ablation_summary.metric_points(resumed) == points[: k + 2] != points


@pytest.mark.parametrize("level", ["1", "2"])
def test_one_level_reads_as_the_default_did(tiny_run, capsys, level: str) -> None:
    run = Path(tiny_run.output_dir)
    assert ablation_summary.main([str(run), "--markdown", "--level", level]) == 0
    header, _, row = capsys.readouterr().out.strip().splitlines()
    assert f"| level-{level} episodes |" in header and not header.startswith("| level |")
    assert row.split("|")[3].strip() == f"{ablation_summary.summarise_run(run, int(level))['agent_steps']:,}"


def test_the_eval_table_reads_each_folders_summary_and_refuses_a_folder_without_one(
    tiny_evals, tmp_path, capsys
) -> None:
    import eval_table

    folders = [Path(tiny_evals["rl"]), Path(tiny_evals["cbf"])]
    assert eval_table.main([str(f) for f in folders]) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    summaries = [json.loads((f / "summary.json").read_text()) for f in folders]
    counts = [r["drone_count"] for r in summaries[0]["rows"]]
    rows = lines[4:]  # under the title, a blank line, the column names and the rule
    assert [line.split("|")[1].strip() for line in rows] == [str(c) for c in counts]
    for line, rl, cbf in zip(rows, summaries[0]["rows"], summaries[1]["rows"], strict=True):
        cells = [c.strip() for c in line.strip("|").split("|")]
        assert cells[1] == f"{rl['effectiveness_mean']:.1f}"
        assert cells[4] == f"{cbf['effectiveness_mean']:.1f}"
        assert cells[5] == f"{cbf['collisions']} of {cbf['episodes']}"
    assert eval_table.main([str(tmp_path)]) == 2
    assert "has no summary.json" in capsys.readouterr().err


def test_the_eval_table_names_the_overrides_that_set_two_folders_apart(tiny_evals, tmp_path, capsys) -> None:
    import shutil

    import eval_table

    cbf = Path(tiny_evals["cbf"])
    other = tmp_path / "cbf-other"
    shutil.copytree(cbf, other)
    manifest = json.loads((other / "manifest.json").read_text())
    manifest["overrides"] = [*manifest["overrides"], "env.scenario.herd_origin=drones", f"out={other}"]
    (other / "manifest.json").write_text(json.dumps(manifest))
    assert eval_table.main([str(cbf), str(other)]) == 0
    header = capsys.readouterr().out.splitlines()[2]
    shared = [o for o in manifest["overrides"] if o.startswith("eval.episodes=")]
    assert shared and shared[0] not in header  # what both folders share is not repeated
    assert header.count("herd_origin=drones") == 3 and "out=" not in header  # its 3 columns, not the path


def test_the_eval_table_names_the_training_run_when_two_folders_evaluated_different_ones(
    tiny_evals, tmp_path, capsys
) -> None:
    import shutil

    import eval_table

    rl = Path(tiny_evals["rl"])
    evaluated = json.loads((rl / "manifest.json").read_text())["extra"]["evaluates"]
    other = tmp_path / "rl-seed-1"
    shutil.copytree(rl, other)
    manifest = json.loads((other / "manifest.json").read_text())
    manifest["extra"]["evaluates"] = "runs/elsewhere/seed-1"
    (other / "manifest.json").write_text(json.dumps(manifest))
    assert eval_table.main([str(rl), str(other)]) == 0
    header = capsys.readouterr().out.splitlines()[2]
    assert header.count("run runs/elsewhere/seed-1") == 3 and header.count(f"run {evaluated}") == 3
    # one run evaluated twice: its folder is what both share, so no column names it
    assert eval_table.main([str(rl), str(rl)]) == 0
    assert "run " not in capsys.readouterr().out.splitlines()[2]


def test_rows_name_the_overrides_that_set_them_apart(tiny_run, tmp_path, capsys) -> None:
    run = Path(tiny_run.output_dir)
    other = tmp_path / "other"
    shutil.copytree(run, other)
    manifest = json.loads((other / "manifest.json").read_text())
    shared = list(manifest["overrides"])
    manifest["overrides"] = [*shared, "algo.gamma=0.999", "seed=7", "+ablation=critic_clocks"]
    (other / "manifest.json").write_text(json.dumps(manifest))
    assert ablation_summary.main([str(run), str(other), "--markdown"]) == 0
    first, second = [line.split("|")[1].strip() for line in capsys.readouterr().out.splitlines()[2:]]
    assert first == "-"  # nothing of its own: what both share is not repeated
    assert second == "critic_clocks, algo.gamma=0.999"  # the seed has its own column


def test_the_seed_table_aggregates_each_setups_seeds_and_refuses_evaluations_that_differ_in_more(
    tiny_evals, tmp_path, capsys
) -> None:
    import shutil

    import seed_table

    seeds = [Path(tiny_evals["rl"]), Path(tiny_evals["rl-level2"])]
    cbf = Path(tiny_evals["cbf"])
    spec = [f"learned={','.join(map(str, seeds))}", f"cbf={cbf}"]
    assert seed_table.main(spec) == 0
    rows = capsys.readouterr().out.strip().splitlines()[4:]
    summaries = [json.loads((f / "summary.json").read_text())["rows"] for f in seeds]
    counts = [r["drone_count"] for r in summaries[0]]
    assert [tuple(c.strip() for c in line.strip("|").split("|")[:3]) for line in rows] == [
        *[("learned", str(c), "2") for c in counts],
        *[("cbf", str(c), "1") for c in counts],
    ]
    for line, *per_seed in zip(rows, *summaries, strict=False):
        cells = [c.strip() for c in line.strip("|").split("|")]
        # each seed's own mean and collisions are its summary's; the pooled mean is their mean (same episodes)
        seed_means = [r["effectiveness_mean"] for r in per_seed]
        assert cells[6] == " / ".join(f"{m:.1f}" for m in seed_means)
        episodes = per_seed[0]["episodes"]
        assert cells[7] == " / ".join(str(r["collisions"]) for r in per_seed) + f" of {episodes}"
        mean, low, high = (float(x) for x in cells[3].translate(str.maketrans("", "", "[],")).split())
        assert mean == pytest.approx(sum(seed_means) / 2, abs=0.051)
        assert low <= mean <= high
        # over whole seeds: a resample is one of the seeds twice or both, so the bounds are seed means
        whole = [float(x) for x in cells[5].translate(str.maketrans("", "", "[],")).split()]
        assert whole == pytest.approx([min(seed_means), max(seed_means)], abs=0.051)
    # the whole-seed interval spans what the seeds' means say, where the stratified one cannot
    assert seed_table.whole_seed_interval([0.0, 0.0, 0.0]) == (0.0, 0.0)
    low, high = seed_table.whole_seed_interval([96.9, 58.6, 0.0])
    assert 0.0 <= low < 20.0 and 80.0 < high == pytest.approx(96.9)  # all three draws the best seed
    # a folder evaluated under another shield is not another seed of the same evaluation
    other = tmp_path / "rl-other-shield"
    shutil.copytree(seeds[1], other)
    summary = json.loads((other / "summary.json").read_text())
    summary["shield"] = "off" if summary["shield"] != "off" else "full"
    (other / "summary.json").write_text(json.dumps(summary))
    assert seed_table.main([f"learned={seeds[0]},{other}"]) == 2
    err = capsys.readouterr().err
    assert "differs from the first folder in shield" in err and str(other) in err
    assert seed_table.main([f"learned={tmp_path}"]) == 2
    assert "has no summary.json" in capsys.readouterr().err
    assert seed_table.main(["no-folders"]) == 2
    assert "NAME=FOLDER" in capsys.readouterr().err
