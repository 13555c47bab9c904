"""A Markdown table of evaluation folders side by side, per drone count, from their ``summary.json`` files.

For stored results (``results/<name>/``): the table is printed from the summaries that ``herdctl eval`` wrote,
so that no figure in it is typed by hand.

    python benchmarks/eval_table.py results/paper_full_seed0/eval-rl results/paper_full_seed0/eval-cbf
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from herdctl.report.document import Table, fmt, markdown_table

# The columns each folder adds, in order.
MEASURES = ("mean effectiveness (%)", "collision endings", "unsafe episodes")


# Overrides that say where a folder's inputs and outputs lie, or what it logs, not what it evaluated.
_PLACES = ("run=", "out=", "eval.trajectory_episodes=", "eval.live")


def _distinct_overrides(folders: list[Path]) -> list[list[str]]:
    """Per folder, the overrides of its evaluation (``manifest.json``) that not every folder shares, so that
    two columns of one controller say what sets them apart (a folder without a manifest has none); where the
    folders evaluated different training runs, also ``run <its folder>``."""
    given = []
    for folder in folders:
        manifest = folder / "manifest.json"
        record = json.loads(manifest.read_text()) if manifest.is_file() else {}
        evaluates = record.get("extra", {}).get("evaluates")
        given.append(
            [o for o in record.get("overrides", []) if not o.startswith(_PLACES)]
            + ([f"run {evaluates}"] if evaluates else [])
        )
    common = set.intersection(*(set(g) for g in given)) if given else set()
    return [
        [o for o in g if o not in common and not o.startswith(("controller=", "eval.split=", "shield="))]
        for g in given
    ]


def table(folders: list[Path]) -> str:
    """The Markdown table (:func:`herdctl.report.document.markdown_table`): one row per drone count of the
    first folder, each folder's controller's mean final effectiveness (%), collision-ended and unsafe
    episodes, with the split and shield in the column names."""
    summaries = [json.loads((f / "summary.json").read_text()) for f in folders]
    extras = _distinct_overrides(folders)
    columns = ["drones"]
    for s, extra in zip(summaries, extras, strict=True):
        conditions = ", ".join([s["split"], f"shield {s['shield']}", *extra])
        name = f"{s['controller']} ({conditions})"
        columns += [f"{name}: {what}" for what in MEASURES]
    by_count = [{r["drone_count"]: r for r in s["rows"]} for s in summaries]
    rows = []
    for count in (r["drone_count"] for r in summaries[0]["rows"]):
        cells = [str(count)]
        for found in (rows_of.get(count) for rows_of in by_count):
            cells += (
                ["-", "-", "-"]
                if found is None
                else [
                    fmt(found["effectiveness_mean"]),
                    f"{found['collisions']} of {found['episodes']}",
                    f"{found['unsafe_episodes']} of {found['episodes']}",
                ]
            )
        rows.append(tuple(cells))
    title = "Final effectiveness and safety per drone count, from " + ", ".join(str(f) for f in folders)
    return markdown_table(Table(title=title, columns=tuple(columns), rows=tuple(rows)))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("folders", nargs="+", type=Path, help="evaluation folders (each with a summary.json)")
    args = parser.parse_args(argv)
    missing = [f for f in args.folders if not (f / "summary.json").is_file()]
    if missing:
        message = f"error: {missing[0]} has no summary.json: give folders written by herdctl eval"
        print(message, file=sys.stderr)
        return 2
    print(table(args.folders))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
