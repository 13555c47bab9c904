"""Every stored result the documents cite is there: a README sentence that quotes ``results/<name>/...``
must point at a file or folder this repository holds, so that a reader can check the figure against it.

Allowed without a file: a glob that matches at least one path (``results/herd_size/rl/cows-*``), and a
benchmark's own results folder before it was first run (``results/paper_table/``, the target of
``herdctl benchmark paper_table``).
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
# A path as the documents write it: results/ then name characters, slashes, dots and globs.
CITED = re.compile(r"results/[A-Za-z0-9_.*/-]+")


def documents() -> list[Path]:
    docs, results = sorted((REPO / "docs").glob("*.md")), sorted(REPO.glob("results/*/README.md"))
    return [REPO / "README.md", *docs, *results]


def cited_paths(text: str) -> set[str]:
    """The ``results/...`` paths of ``text``, without a sentence's trailing full stop, comma or slash."""
    return {m.rstrip(".,/") for m in CITED.findall(text) if "<" not in m}


def missing(path: str) -> bool:
    if "*" in path:
        return not any(REPO.glob(path))
    if (REPO / path).exists():
        return False
    parts = Path(path).parts
    return not (len(parts) == 2 and (REPO / "conf" / "benchmark" / f"{parts[1]}.yaml").is_file())


def test_the_pattern_reads_paths_as_the_documents_write_them() -> None:
    text = "see `results/a_b/table.md`, results/c/ and results/d/rl/cows-* or results/<name>/x."
    assert cited_paths(text) == {"results/a_b/table.md", "results/c", "results/d/rl/cows-*"}
    assert missing("results/no_such_result/table.md") and missing("results/no_such_benchmark")
    assert missing("results/paper_table_2h/no-such-*")
    assert not missing("results/paper_table")  # a benchmark's folder, before its first run
    assert not missing("results/paper_table_2h/headline.md")


@pytest.mark.parametrize("document", documents(), ids=lambda p: str(p.relative_to(REPO)))
def test_every_cited_result_is_stored(document: Path) -> None:
    absent = sorted(p for p in cited_paths(document.read_text(encoding="utf-8")) if missing(p))
    assert not absent, f"{document.relative_to(REPO)} cites results that are not in the repository: {absent}"
