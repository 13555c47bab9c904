"""Benchmark: ``herdctl report`` over 1,000 evaluation episodes (issue 7: at most 30 s).

Writes two evaluation folders with ``herdctl eval`` itself (:func:`herdctl.evaluate.command.evaluate`),
of two scripted controllers that are cheap to step (``rush`` and ``random``, shield off), each over 4, 6,
8, 10 and 12 drones x 100 episodes of 80 s (series at 10 Hz, scenes of the first 3 episodes of each drone
count), i.e. the paper's protocol for two controllers: the report reads as many episodes, series and scenes
as for the learned controller and CBF. Then times :func:`herdctl.report.build.make_report` over both
(reading ``episodes.csv`` and ``eval.mcap``, every figure and table, HTML, Markdown, the rich tables into a
buffer), as the median of repeats, and once more phase by phase. Writing the inputs is not timed (it takes
minutes at the full size: ``--episodes`` and ``--duration`` shrink it).

Run: ``.venv/bin/python benchmarks/bench_report.py [--repeats N] [--episodes N] [--duration S]`` (or
``main()``).
"""

from __future__ import annotations

import argparse
import io
import statistics
import sys
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from common import print_table  # noqa: E402
from rich.console import Console  # noqa: E402

from herdctl.evaluate.command import evaluate  # noqa: E402
from herdctl.report.build import draw_figures, make_report  # noqa: E402
from herdctl.report.compute import ReportOptions, compute_report  # noqa: E402
from herdctl.report.inputs import load_inputs  # noqa: E402

COUNTS = (4, 6, 8, 10, 12)
CONTROLLERS = ("rush", "random")
TARGET_S = 30.0


def write_inputs(root: Path, episodes: int, duration_s: float) -> list[Path]:
    """The two evaluation folders, written by ``herdctl eval``: ``2 x len(COUNTS) x episodes`` episodes."""
    protocol = [
        f"eval.drone_counts=[{','.join(map(str, COUNTS))}]",
        f"eval.episodes={episodes}",
        f"eval.episode_seconds={duration_s}",
        "eval.trajectory_episodes=3",
        "shield=off",
    ]
    quiet = Console(file=io.StringIO())
    return [evaluate([f"controller={c}", *protocol, f"out={root / c}"], console=quiet) for c in CONTROLLERS]


def time_report(folders: Sequence[Path], out: Path, repeats: int) -> list[float]:
    """Seconds of each of ``repeats`` whole reports."""
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        make_report(folders, out, ReportOptions(), console=Console(file=io.StringIO(), width=160))
        times.append(time.perf_counter() - start)
    return times


def time_phases(folders: Sequence[Path], out: Path) -> list[tuple[str, float]]:
    """Seconds of reading, computing and drawing, once."""
    phases = []
    start = time.perf_counter()
    inputs = load_inputs(folders)
    phases.append(("read episodes.csv, summary.json, eval.mcap", time.perf_counter() - start))
    start = time.perf_counter()
    data = compute_report(inputs)
    phases.append(("compute figure and table data (bootstrap included)", time.perf_counter() - start))
    start = time.perf_counter()
    draw_figures(data, out)
    phases.append(("draw and write the PNGs", time.perf_counter() - start))
    return phases


def main(argv: Sequence[str] | None = None) -> dict[str, float]:
    """Run the benchmark and print its table; returns the median seconds and the episode count."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--episodes", type=int, default=100, help="episodes per controller and drone count")
    parser.add_argument("--duration", type=float, default=80.0, help="episode length, s")
    args = parser.parse_args([] if argv is None else argv)
    with tempfile.TemporaryDirectory(prefix="bench-report-") as tmp:
        root = Path(tmp)
        start = time.perf_counter()
        folders = write_inputs(root, args.episodes, args.duration)
        setup_s = time.perf_counter() - start
        episodes = 2 * len(COUNTS) * args.episodes
        size_mb = sum((f / "logs" / "eval.mcap").stat().st_size for f in folders) / 1e6
        times = time_report(folders, root / "out", args.repeats)
        phases = time_phases(folders, root / "phases")
    median = statistics.median(times)
    rows = [
        (
            f"report over {episodes} episodes (median of {args.repeats})",
            f"{median:.2f} s",
            f"<= {TARGET_S:.0f} s",
        ),
        ("  fastest / slowest", f"{min(times):.2f} / {max(times):.2f} s", ""),
        *[(f"  {name}", f"{seconds:.2f} s", "") for name, seconds in phases],
        (
            f"inputs: 2 eval folders, eval.mcap {size_mb:.0f} MB in all (written, not timed)",
            f"{setup_s:.1f} s",
            "",
        ),
    ]
    print_table("herdctl report (benchmarks/bench_report.py)", ("what", "time", "target"), rows)
    verdict = "meets" if median <= TARGET_S else "MISSES"
    print(f"{verdict} the {TARGET_S:.0f} s target for {episodes} episodes")
    return {"median_s": median, "episodes": float(episodes)}


if __name__ == "__main__":
    main(sys.argv[1:])
