"""How each ablation of the paper preset ends its training episodes: a table from a sweep's run folders.

The paper preset's level-1 training ends more and more episodes in a drone-drone collision as it learns
(docs/reproduction.md, "Results"). This reads the ``/train/metrics`` points of every run of a sweep such as

    herdctl train -m +experiment=paper +ablation=none,no_penalty,box_spawn,... \\
        curriculum.stop_level=0 curriculum.budget_scale=0.5 train.eval.every=0 seed=0

and prints, per ablation and seed, the share of training episodes that ended in a collision, in success and
at the time limit: over the first logged rollout (the untrained policy) and over the last quarter of the
run's agent-steps (what the policy learnt), with a 95 % Wilson interval on the last quarter's collision
share (episodes are the trials), the last quarter's mean effectiveness at the ending and mean episode
length (where the log has them: ``episode_seconds`` since 3893245), and the policy's entropy at the level's
last update (the exploration noise it still acts with: SB3's ``loss/entropy_loss``, negated).

    python benchmarks/ablation_summary.py runs/sweeps/<date>/<time>-paper [more sweep folders] [--markdown]

``--level N`` (1-based, default 1) reads level N's points instead, its windows taken over that level's own
agent-steps (from the end of the level before it); ``--level all`` gives one row per level a run trained,
which is how a whole curriculum's run is read (one run folder is also accepted in place of a sweep).

A resumed run's points come from every attempt's log (``train.mcap``, ``train-2.mcap``, ...), in order; an
attempt's points from the next attempt's first agent-step on are dropped, since the resumed attempt played
those rollouts again from its checkpoint.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from dataclasses import dataclass
from pathlib import Path

from herdctl.report.inputs import attempt_logs
from herdctl.report.train_data import record_metric
from herdctl.tracking import McapLogReader, flatten_metrics

# Overrides that name a run, its seed (a column of its own) or its ablation, not what it trained.
_NOT_NAMED = ("+ablation=", "seed=", "name=", "resume=", "hydra.", "train.display=")
ENDINGS = ("collision", "success", "time_limit", "centroid_distance", "isolation", "altitude")
# Per-episode means the windows log over their ended episodes: the winding-number effectiveness at the
# ending [%] (what a herding level is for) and the episode length [s] (an objective that pays for ending
# early shows as episodes that shorten).
MEANS = ("effectiveness", "episode_seconds")


@dataclass
class Window:
    """Episode endings summed over some ``/train/metrics`` points."""

    episodes: int = 0
    endings: dict[str, int] | None = None
    # per-episode means of the points, summed weighted by their episodes: (sum, episodes)
    means: dict[str, tuple[float, int]] | None = None

    def add(self, point: dict) -> None:
        episodes = int(point["episodes"])
        self.episodes += episodes
        self.endings = self.endings or dict.fromkeys(ENDINGS, 0)
        for name in ENDINGS:
            self.endings[name] += int(point.get(f"endings/{name}", 0))
        self.means = self.means or dict.fromkeys(MEANS, (0.0, 0))
        for name in MEANS:
            # NaN where no episode ended (null) or the log predates the metric (absent)
            value = record_metric(point, name)
            if episodes and math.isfinite(value):
                total, count = self.means[name]
                self.means[name] = (total + value * episodes, count + episodes)

    def share(self, name: str) -> float:
        return self.endings[name] / self.episodes if self.episodes and self.endings else math.nan

    def mean(self, name: str) -> float:
        """The mean of ``name`` over the window's ended episodes that report it (NaN where none do)."""
        total, count = (self.means or {}).get(name, (0.0, 0))
        return total / count if count else math.nan


def wilson(successes: int, trials: int, z: float = 1.96) -> tuple[float, float]:
    """The 95 % Wilson score interval of a binomial share."""
    if trials == 0:
        return math.nan, math.nan
    p = successes / trials
    centre = (p + z * z / (2 * trials)) / (1 + z * z / trials)
    half = z * math.sqrt(p * (1 - p) / trials + z * z / (4 * trials * trials)) / (1 + z * z / trials)
    return centre - half, centre + half


def metric_points(run: Path) -> list[dict]:
    """``run``'s ``/train/metrics`` points over all its attempts, each agent-step once (module doc)."""
    points: list[dict] = []
    for log in attempt_logs(run / "logs"):
        attempt = [flatten_metrics(m.data) for m in McapLogReader(log).iter_messages("/train/metrics")]
        if attempt:
            resumed_at = int(attempt[0]["agent_steps"])
            points = [p for p in points if int(p["agent_steps"]) < resumed_at] + attempt
    return points


def trained_levels(run: Path) -> list[int]:
    """The 1-based levels with ``/train/metrics`` points in ``run``'s training logs, in order."""
    return sorted({int(p["level"]) for p in metric_points(run) if "level" in p})


def summarise_run(run: Path, level: int = 1) -> dict | None:
    """One run folder's row for ``level`` (1-based), or None where it has no metrics of that level."""
    manifest_path = run / "manifest.json"
    if not manifest_path.is_file() or not attempt_logs(run / "logs"):
        return None
    manifest = json.loads(manifest_path.read_text())
    ablation = next(
        (o.split("=", 1)[1] for o in manifest.get("overrides", []) if o.startswith("+ablation=")), "-"
    )
    every = metric_points(run)
    points = [p for p in every if p.get("level") == level]
    if not points:
        return None
    # The level's agent-steps run from the last point of the levels before it (0 for the first level).
    start = max((int(p["agent_steps"]) for p in every if int(p.get("level", 0)) < level), default=0)
    total = max(int(p["agent_steps"]) for p in points)
    first, last = Window(), Window()
    first.add(points[0])
    for p in points:
        if int(p["agent_steps"]) - start > 0.75 * (total - start):
            last.add(p)
    low, high = wilson(last.endings["collision"], last.episodes)
    record = manifest.get("extra", {}).get(f"level_{level}", {})
    return {
        "level": level,
        "level_name": str(points[0].get("level_name", "")),
        "ablation": ablation,
        "seed": manifest.get("seed"),
        "status": manifest.get("status"),
        "agent_steps": total - start,
        "episodes": int(record.get("episodes", 0)),
        "mastered": bool(record.get("mastered", False)),
        "first_collision": first.share("collision"),
        "first_episodes": first.episodes,
        "first_success": first.share("success"),
        "last_collision": last.share("collision"),
        "last_collision_ci": (low, high),
        "last_success": last.share("success"),
        "last_time_limit": last.share("time_limit"),
        "last_other": sum(last.share(n) for n in ("centroid_distance", "isolation", "altitude")),
        "last_effectiveness": last.mean("effectiveness"),
        "last_seconds": last.mean("episode_seconds"),
        "last_episodes": last.episodes,
        # the policy's entropy at the level's last update: how much exploration noise it still acts with
        "last_entropy": record_metric(points[-1], "entropy"),
        "agent_steps_per_s": manifest.get("extra", {}).get("agent_steps_per_s", math.nan),
        "revision": manifest.get("git_revision", "")[:7],
        "overrides": [str(o) for o in manifest.get("overrides", [])],
        "path": str(run),
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("sweeps", nargs="+", type=Path, help="sweep folders (or single run folders)")
    parser.add_argument("--markdown", action="store_true", help="print a Markdown table")
    parser.add_argument(
        "--level", default="1", help="the 1-based level to read (default 1), or 'all' for a row per level"
    )
    args = parser.parse_args(argv)
    if args.level != "all" and not (args.level.isdigit() and int(args.level) >= 1):
        print(f"error: --level {args.level!r} is not allowed: a level number >= 1, or 'all'", file=sys.stderr)
        return 2
    rows = []
    for sweep in args.sweeps:
        if not sweep.is_dir():
            print(f"error: {sweep} is not a folder", file=sys.stderr)
            return 2
        candidates = [sweep] if (sweep / "manifest.json").is_file() else sorted(sweep.iterdir())
        for run in (c for c in candidates if c.is_dir()):
            levels = trained_levels(run) if args.level == "all" else [int(args.level)]
            rows += [r for r in (summarise_run(run, n) for n in levels) if r is not None]
    if not rows:
        what = "any level's" if args.level == "all" else f"level-{args.level}"
        print(f"error: no training run with {what} metrics under the given folders", file=sys.stderr)
        return 2

    # Overrides that set one row apart from the others (beside its +ablation), named in its ablation cell.
    common = set.intersection(*(set(r["overrides"]) for r in rows))
    for r in rows:
        extra = [o for o in r["overrides"] if o not in common and not o.startswith(_NOT_NAMED)]
        r["ablation_cell"] = ", ".join([r["ablation"], *extra]) if extra else r["ablation"]

    def pct(x: float) -> str:
        return "-" if math.isnan(x) else f"{100 * x:.0f} %"

    by_level = args.level == "all"
    header = (
        ("| level " if by_level else "")
        + "| ablation | seed | agent-steps | "
        + ("level episodes" if by_level else f"level-{args.level} episodes")
        + " | collisions, first rollout "
        "| success, first rollout "
        "| collisions, last quarter [95 % CI] | success, last quarter | time limit, last quarter "
        "| herd lost, isolation or altitude, last quarter "
        "| effectiveness at the end, last quarter [%] | episode length, last quarter [s] "
        "| policy entropy, last update [nats] "
        "| agent-steps/s | revision |"
    )
    if args.markdown:
        print(header)
        print("|" + "---|" * (header.count("|") - 1))
    for r in rows:
        low, high = r["last_collision_ci"]
        cells = [f"{r['level']} {r['level_name']}"] if by_level else []
        cells += [
            r["ablation_cell"],
            str(r["seed"]),
            f"{r['agent_steps']:,}",
            str(r["episodes"]),
            f"{pct(r['first_collision'])} of {r['first_episodes']}",
            pct(r["first_success"]),
            f"{pct(r['last_collision'])} of {r['last_episodes']} [{pct(low)}, {pct(high)}]",
            pct(r["last_success"]),
            pct(r["last_time_limit"]),
            pct(r["last_other"]),
            "-" if math.isnan(r["last_effectiveness"]) else f"{r['last_effectiveness']:.1f}",
            "-" if math.isnan(r["last_seconds"]) else f"{r['last_seconds']:.1f}",
            f"{r['last_entropy']:.2f}",
            f"{r['agent_steps_per_s']:,.0f}",
            r["revision"] + ("" if r["status"] == "completed" else f" ({r['status']})"),
        ]
        print("| " + " | ".join(cells) + " |" if args.markdown else "  ".join(cells))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
