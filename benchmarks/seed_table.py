"""Several training seeds of each setup, aggregated: a Markdown table from their evaluation folders.

A comparison of two training setups needs more than one seed each ("Results are claims"): this prints, for
each setup and drone count, the mean final effectiveness over all its seeds' episodes with its 95 %
stratified-bootstrap interval over the training seeds (rliable, as ``herdctl benchmark`` computes its
cells: :func:`herdctl.benchmark.stats.cell_stats`), the IQM with its interval, the mean's interval over whole
seeds, each seed's own mean, and the collision-ended episodes of each seed.

The two intervals answer different questions. rliable's stratified bootstrap draws the seeds anew for every
scenario, so it says how much the mean would move if each scenario's seed were another; a policy that fails
or succeeds as a whole (one seed herds nowhere, another everywhere) averages out over 100 scenarios and
leaves it narrow. The whole-seed bootstrap draws whole policies (rows), so it says how much the mean would
move with other training seeds; with 3 seeds it can only span their means, and it is the one to read before
a claim that one setup trains better than another.

Every folder of a setup must have evaluated the same scenarios under the same shield, split and eval seed
(checked), so that the seeds differ in their training alone.

    python benchmarks/seed_table.py control=results/x/control/eval-off,results/x/control-seed1/eval-off \\
        penalty=results/x/penalty/eval-off,results/x/penalty-seed1/eval-off
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
from pathlib import Path

import numpy as np

from herdctl.benchmark.stats import _truthy, cell_stats
from herdctl.report.document import Table, fmt, markdown_table

# What every folder of a table must share with the others (summary.json keys): the setups may differ in
# their training alone.
SAME = ("split", "seed", "shield", "cattle", "task")
WHOLE_SEED_REPS = 2000  # resamples of the whole-seed bootstrap
WHOLE_SEED_SEED = 0  # ... drawn from this seed, so the same folders print the same bounds


def whole_seed_interval(per_seed_means: list[float] | tuple[float, ...]) -> tuple[float, float]:
    """The 95 % percentile bootstrap interval of the mean over seeds, each resample a draw of whole seeds
    (rows) with replacement. A resample's mean over all its episodes is the mean of its rows' means (every
    seed played the same scenarios), so the seeds' means are all it needs."""
    means = np.asarray(per_seed_means, dtype=float)
    rng = np.random.default_rng(WHOLE_SEED_SEED)
    draws = means[rng.integers(0, means.size, size=(WHOLE_SEED_REPS, means.size))].mean(axis=1)
    low, high = np.percentile(draws, [2.5, 97.5])
    return float(low), float(high)


class SeedTableError(ValueError):
    """Folders that cannot be aggregated: missing files or evaluations that differ in more than training."""


def _setup(spec: str) -> tuple[str, list[Path]]:
    name, sep, folders = spec.partition("=")
    if not sep or not name or not folders:
        raise SeedTableError(f"{spec!r}: give a setup as NAME=FOLDER[,FOLDER...]")
    return name, [Path(f) for f in folders.split(",") if f]


def _read(folder: Path) -> tuple[dict, list[dict]]:
    summary, episodes = folder / "summary.json", folder / "episodes.csv"
    for f in (summary, episodes):
        if not f.is_file():
            raise SeedTableError(f"{folder} has no {f.name}: give folders written by herdctl eval")
    with episodes.open(newline="") as handle:
        return json.loads(summary.read_text()), list(csv.DictReader(handle))


def table(setups: list[tuple[str, list[Path]]], dt: float = 1.0 / 60.0) -> str:
    """The Markdown table: one row per setup and drone count (the drone counts of the first folder)."""
    read = [[_read(f) for f in folders] for _, folders in setups]
    first = read[0][0][0]
    for (_, folders), evaluations in zip(setups, read, strict=True):
        for (summary, _), folder in zip(evaluations, folders, strict=True):
            differ = [k for k in SAME if summary.get(k) != first.get(k)]
            if differ:
                raise SeedTableError(
                    f"{folder} differs from the first folder in {', '.join(differ)} "
                    f"({', '.join(f'{k}={summary.get(k)!r}' for k in differ)}): the seeds of a table may "
                    "differ in their training alone"
                )
    counts = [int(r["drone_count"]) for r in first["rows"]]
    rows = []
    for (name, folders), evaluations in zip(setups, read, strict=True):
        for count in counts:
            runs = [[e for e in episodes if int(e["drone_count"]) == count] for _, episodes in evaluations]
            if not all(runs):
                missing = [str(f) for f, r in zip(folders, runs, strict=True) if not r]
                raise SeedTableError(f"{', '.join(missing)}: no episodes at {count} drones")
            cell = cell_stats(runs, dt)
            collisions = [sum(_truthy(e["collided"]) for e in r) for r in runs]
            e, q = cell.effectiveness, cell.iqm
            low, high = whole_seed_interval(cell.per_run_mean)
            rows.append(
                (
                    name,
                    str(count),
                    str(cell.runs),
                    f"{fmt(e.value)} [{fmt(e.low)}, {fmt(e.high)}]",
                    f"{fmt(q.value)} [{fmt(q.low)}, {fmt(q.high)}]",
                    f"[{fmt(low)}, {fmt(high)}]",
                    " / ".join(fmt(m) for m in cell.per_run_mean),
                    " / ".join(str(c) for c in collisions) + f" of {cell.episodes}",
                )
            )
    title = (
        f"Final effectiveness over training seeds ({first['split']} split, eval seed {first['seed']}, shield "
        f"{first['shield']}; 95 % intervals: rliable's stratified bootstrap, the seeds drawn per scenario, "
        "and the bootstrap over whole seeds)"
    )
    columns = (
        "setup",
        "drones",
        "seeds",
        "mean effectiveness [95 % CI] (%)",
        "IQM [95 % CI] (%)",
        "mean: interval over whole seeds (%)",
        "per seed (%)",
        "collision endings per seed",
    )
    return markdown_table(Table(title=title, columns=columns, rows=tuple(rows)))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("setups", nargs="+", help="NAME=FOLDER[,FOLDER...]: one setup's evaluation folders")
    args = parser.parse_args(argv)
    try:
        print(table([_setup(s) for s in args.setups]))
    except SeedTableError as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
