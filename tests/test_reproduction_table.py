"""docs/reproduction.md and the composed +experiment=paper config cannot drift apart: every row of the
settings table names a herdctl key and value, and the value is what `herdctl config +experiment=paper`
composes (or, for ``levels:`` rows, what each curriculum level's task holds)."""

from __future__ import annotations

import math
import re
from pathlib import Path
from typing import Any

import pytest
import yaml

from herdctl.config.hydra import compose
from herdctl.config.mapping import to_container, to_dict
from herdctl.train.plan import plan_training

DOC = Path(__file__).resolve().parent.parent / "docs" / "reproduction.md"
HEADER = [
    "setting",
    "paper (section / eq.)",
    "authors' code (file)",
    "herdctl key",
    "herdctl value",
    "source",
    "why",
]
SOURCES = {"paper", "authors' code", "herdctl"}


def _cells(line: str) -> list[str]:
    """The cells of a Markdown table row; ``\\|`` inside a cell is a literal bar."""
    parts = re.split(r"(?<!\\)\|", line.strip())[1:-1]
    return [p.strip().replace("\\|", "|") for p in parts]


def table_rows() -> list[dict[str, str]]:
    """The settings table's rows, as dicts keyed by the header."""
    lines = DOC.read_text().splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith("|") and _cells(line) == HEADER)
    rows = []
    for line in lines[start + 2 :]:
        if not line.startswith("|"):
            break
        cells = _cells(line)
        assert len(cells) == len(HEADER), f"row {cells[0]!r}: {len(cells)} cells, expected {len(HEADER)}"
        rows.append(dict(zip(HEADER, cells, strict=True)))
    return rows


def _code(cell: str) -> str | None:
    """The text inside a cell's backticks, or None for a cell that is not one code span."""
    m = re.fullmatch(r"`([^`]*)`", cell)
    return m.group(1) if m else None


def _lookup(data: Any, key: str, row: str) -> Any:
    node = data
    for part in re.findall(r"[^.\[\]]+|\[\d+\]", key):
        if part.startswith("["):
            node = node[int(part[1:-1])]
        else:
            assert isinstance(node, dict) and part in node, f"row {row!r}: no key {key!r} ({part!r} missing)"
            node = node[part]
    return node


_PLANS: dict[tuple[str, ...], Any] = {}


def _plan(extra: tuple[str, ...]):
    if extra not in _PLANS:
        _PLANS[extra] = plan_training(compose(["+experiment=paper", *extra]))
    return _PLANS[extra]


def _level_dict(plan, k: int) -> dict[str, Any]:
    level = plan.curriculum.levels[k]
    return {**to_dict(plan.tasks[k]), **to_dict(level)}


def resolve(key: str, row: str) -> Any:
    """What the config holds under a table row's herdctl key (see docs/reproduction.md for the forms)."""
    if key.startswith("with "):
        override, _, inner = key[len("with ") :].partition(": ")
        return _lookup(to_container(compose(["+experiment=paper", override])), inner, row)
    plan = _plan(())
    names = [level.name for level in plan.curriculum.levels]
    head, sep, inner = key.partition(": ")
    if sep and head == "levels":
        return [_lookup(_level_dict(plan, k), inner, row) for k in range(len(names))]
    if sep:
        assert head in names, f"row {row!r}: no level {head!r}: allowed {', '.join(names)}"
        return _lookup(_level_dict(plan, names.index(head)), inner, row)
    return _lookup(plan.config, key, row)


def same(expected: Any, actual: Any) -> bool:
    if isinstance(expected, list) and isinstance(actual, (list, tuple)):
        return len(expected) == len(actual) and all(same(e, a) for e, a in zip(expected, actual, strict=True))
    if isinstance(expected, bool) or isinstance(actual, bool):
        return expected is actual
    if isinstance(expected, (int, float)) and isinstance(actual, (int, float)):
        return math.isclose(float(expected), float(actual), rel_tol=1e-9, abs_tol=1e-12)
    return expected == actual


ROWS = table_rows()


def test_the_table_covers_the_papers_setup():
    settings = [row["setting"] for row in ROWS]
    assert len(settings) == len(set(settings)), "every setting once"
    checked = [row for row in ROWS if row["herdctl key"] != "—"]
    assert len(checked) >= 80
    for topic in (
        "drone spawn",
        "group objective",
        "weight: dense enclosure, per level",
        "PPO: minibatch",
        "budget per level",
        "promotion",
        "evaluation: episodes",
        "bonus: when paid",
    ):
        assert topic in settings, topic


@pytest.mark.parametrize("row", ROWS, ids=[row["setting"] for row in ROWS])
def test_each_row_is_what_the_config_composes(row):
    name = row["setting"]
    assert row["source"] in SOURCES, f"row {name!r}: source {row['source']!r} is not one of {sorted(SOURCES)}"
    if row["source"] == "herdctl":
        assert row["why"], f"row {name!r}: a herdctl choice needs its reason"
    if row["herdctl key"] == "—":
        assert row["herdctl value"] and _code(row["herdctl value"]) is None, (
            f"row {name!r}: describe it in words"
        )
        return
    key, value = _code(row["herdctl key"]), _code(row["herdctl value"])
    assert key is not None and value is not None, f"row {name!r}: key and value must each be one `code` span"
    expected = yaml.safe_load(value)
    actual = resolve(key, name)
    assert same(expected, actual), (
        f"row {name!r}: {key} is {actual!r} in the composed config, the table says {value}"
    )


def test_a_changed_value_would_be_caught():
    """The comparison is not vacuous: a value the config does not hold fails, naming the row."""
    row = next(r for r in ROWS if r["herdctl key"] == "`reward.drone_drone.r_max`")
    assert same(yaml.safe_load(_code(row["herdctl value"])), resolve("reward.drone_drone.r_max", "r_max"))
    assert not same(8.0, resolve("reward.drone_drone.r_max", "r_max"))
    assert not same([0.0] * 7, resolve("levels: reward.weights.enclosure", "enclosure"))
