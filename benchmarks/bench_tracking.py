"""MCAP logging speed (tracking layer): messages per second written and read back.

Two workloads, each timed over repeats (median reported, after one warm-up):

- metrics: one JSON metric set as train writes once per PPO update (12 numbers in 3 groups);
- scene: one ``foxglove.SceneUpdate`` per episode step with 12 drones and 16 cows (foxglove-sdk, protobuf).

Run: ``make bench`` or ``.venv/bin/python benchmarks/bench_tracking.py [--repeats N] [--messages N]``.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from collections.abc import Sequence
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import median_rate, print_table  # noqa: E402

from herdctl.tracking import McapLogReader, McapLogWriter  # noqa: E402

DRONES = 12
COWS = 16


def metrics(i: int) -> dict[str, float]:
    """A metric set like train's per-update one."""
    return {
        "timesteps": 4096 * i,
        "level": 3,
        "success_rate": 0.25,
        "steps_per_s": 61234.5,
        "collisions": 2,
        "reward/centroid": 0.41 + 1e-4 * i,
        "reward/spacing": 0.17,
        "reward/standoff": 0.05,
        "reward/collision": -0.01,
        "loss/policy": -0.0123,
        "loss/value": 0.456,
        "loss/entropy": -1.234,
    }


def write_metrics(path: Path, n: int) -> int:
    """Write ``n`` metric sets to ``path``; returns ``n``."""
    with McapLogWriter(path, overwrite=True) as log:
        for i in range(n):
            log.write_metrics("/train/metrics", metrics(i), 0.5 * i)
    return n


def write_scenes(path: Path, drones: np.ndarray, cows: np.ndarray) -> int:
    """Write one scene per step of ``drones`` ``(T, D, 2)`` and ``cows`` ``(T, C, 2)``; returns ``T``."""
    with McapLogWriter(path, overwrite=True) as log:
        for t in range(drones.shape[0]):
            log.write_scene("/train/episodes/0/scene", 0.1 * t, drones[t], cows[t])
    return drones.shape[0]


def read_all(path: Path) -> int:
    """Read and decode every message of ``path``; returns how many."""
    return len(McapLogReader(path).read())


def main(argv: Sequence[str] | None = None) -> int:
    """Run the benchmark and print its table; ``argv`` as on the command line (default: none)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5, help="timed repeats per row (median reported)")
    parser.add_argument("--messages", type=int, default=3000, help="messages per repeat")
    args = parser.parse_args([] if argv is None else argv)
    n, repeats = args.messages, args.repeats
    rng = np.random.default_rng(0)
    # Smooth random walks, like real trajectories (which compress better than white noise).
    drones = np.cumsum(rng.normal(0.0, 0.02, (n, DRONES, 2)), axis=0)
    cows = 5.0 + np.cumsum(rng.normal(0.0, 0.005, (n, COWS, 2)), axis=0)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        m_path, s_path = Path(tmp) / "metrics.mcap", Path(tmp) / "scene.mcap"
        for label, run, path in (
            ("write metrics (12 values)", lambda: write_metrics(m_path, n), m_path),
            (f"write scene ({DRONES}+{COWS})", lambda: write_scenes(s_path, drones, cows), s_path),
            ("read metrics", lambda: read_all(m_path), m_path),
            ("read scene", lambda: read_all(s_path), s_path),
        ):
            rate, rates = median_rate(run, repeats=repeats)
            size = path.stat().st_size / n
            rows.append((label, f"{rate:,.0f}", f"{min(rates):,.0f}-{max(rates):,.0f}", f"{size:.0f}"))
    print_table(
        f"MCAP logging, {n} messages x {repeats} repeats",
        ("workload", "median msg/s", "range msg/s", "bytes/msg on disk"),
        rows,
    )
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
