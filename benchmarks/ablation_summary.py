"""How each ablation of the paper preset ends its training episodes: a table from a sweep's run folders.

The paper preset's level-1 training ends more and more episodes in a drone-drone collision as it learns
(docs/reproduction.md, "Results"). This reads the ``/train/metrics`` points of every run of a sweep such as

    herdctl train -m +experiment=paper +ablation=none,no_penalty,box_spawn,... \\
        curriculum.stop_level=0 curriculum.budget_scale=0.5 train.eval.every=0 seed=0

and prints, per ablation and seed, the share of training episodes that ended in a collision, in success and
at the time limit: over the first logged rollout (the untrained policy) and over the last quarter of the
run's agent-steps (what the policy learnt), with a 95 % Wilson interval on the last quarter's collision
share (episodes are the trials).

    python benchmarks/ablation_summary.py runs/sweeps/<date>/<time>-paper [more sweep folders] [--markdown]
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from dataclasses import dataclass
from pathlib import Path

from herdctl.tracking import McapLogReader, flatten_metrics

ENDINGS = ("collision", "success", "time_limit", "centroid_distance", "isolation", "altitude")


@dataclass
class Window:
    """Episode endings summed over some ``/train/metrics`` points."""

    episodes: int = 0
    endings: dict[str, int] | None = None

    def add(self, point: dict) -> None:
        self.episodes += int(point["episodes"])
        self.endings = self.endings or dict.fromkeys(ENDINGS, 0)
        for name in ENDINGS:
            self.endings[name] += int(point.get(f"endings/{name}", 0))

    def share(self, name: str) -> float:
        return self.endings[name] / self.episodes if self.episodes and self.endings else math.nan


def wilson(successes: int, trials: int, z: float = 1.96) -> tuple[float, float]:
    """The 95 % Wilson score interval of a binomial share."""
    if trials == 0:
        return math.nan, math.nan
    p = successes / trials
    centre = (p + z * z / (2 * trials)) / (1 + z * z / trials)
    half = z * math.sqrt(p * (1 - p) / trials + z * z / (4 * trials * trials)) / (1 + z * z / trials)
    return centre - half, centre + half


def summarise_run(run: Path) -> dict | None:
    """One run folder's row, or None where it is not a finished training run with metrics."""
    manifest_path = run / "manifest.json"
    log = run / "logs" / "train.mcap"
    if not manifest_path.is_file() or not log.is_file():
        return None
    manifest = json.loads(manifest_path.read_text())
    ablation = next(
        (o.split("=", 1)[1] for o in manifest.get("overrides", []) if o.startswith("+ablation=")), "-"
    )
    points = [flatten_metrics(m.data) for m in McapLogReader(log).iter_messages("/train/metrics")]
    points = [p for p in points if p.get("level") == 1]
    if not points:
        return None
    total = max(int(p["agent_steps"]) for p in points)
    first, last = Window(), Window()
    first.add(points[0])
    for p in points:
        if int(p["agent_steps"]) > 0.75 * total:
            last.add(p)
    low, high = wilson(last.endings["collision"], last.episodes)
    level = manifest.get("extra", {}).get("level_1", {})
    return {
        "ablation": ablation,
        "seed": manifest.get("seed"),
        "status": manifest.get("status"),
        "agent_steps": total,
        "episodes": int(level.get("episodes", 0)),
        "mastered": bool(level.get("mastered", False)),
        "first_collision": first.share("collision"),
        "first_episodes": first.episodes,
        "first_success": first.share("success"),
        "last_collision": last.share("collision"),
        "last_collision_ci": (low, high),
        "last_success": last.share("success"),
        "last_time_limit": last.share("time_limit"),
        "last_other": sum(last.share(n) for n in ("centroid_distance", "isolation", "altitude")),
        "last_episodes": last.episodes,
        "agent_steps_per_s": manifest.get("extra", {}).get("agent_steps_per_s", math.nan),
        "revision": manifest.get("git_revision", "")[:7],
        "path": str(run),
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("sweeps", nargs="+", type=Path, help="sweep folders (or single run folders)")
    parser.add_argument("--markdown", action="store_true", help="print a Markdown table")
    args = parser.parse_args(argv)
    rows = []
    for sweep in args.sweeps:
        if not sweep.is_dir():
            print(f"error: {sweep} is not a folder", file=sys.stderr)
            return 2
        candidates = [sweep] if (sweep / "manifest.json").is_file() else sorted(sweep.iterdir())
        rows += [r for r in (summarise_run(c) for c in candidates if c.is_dir()) if r is not None]
    if not rows:
        print("error: no training run with level-1 metrics under the given folders", file=sys.stderr)
        return 2

    def pct(x: float) -> str:
        return "-" if math.isnan(x) else f"{100 * x:.0f} %"

    header = (
        "| ablation | seed | agent-steps | level-1 episodes | collisions, first rollout "
        "| success, first rollout "
        "| collisions, last quarter [95 % CI] | success, last quarter | time limit, last quarter "
        "| herd lost, isolation or altitude, last quarter "
        "| agent-steps/s | revision |"
    )
    if args.markdown:
        print(header)
        print("|" + "---|" * (header.count("|") - 1))
    for r in rows:
        low, high = r["last_collision_ci"]
        cells = [
            r["ablation"],
            str(r["seed"]),
            f"{r['agent_steps']:,}",
            str(r["episodes"]),
            f"{pct(r['first_collision'])} of {r['first_episodes']}",
            pct(r["first_success"]),
            f"{pct(r['last_collision'])} of {r['last_episodes']} [{pct(low)}, {pct(high)}]",
            pct(r["last_success"]),
            pct(r["last_time_limit"]),
            pct(r["last_other"]),
            f"{r['agent_steps_per_s']:,.0f}",
            r["revision"] + ("" if r["status"] == "completed" else f" ({r['status']})"),
        ]
        print("| " + " | ".join(cells) + " |" if args.markdown else "  ".join(cells))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
