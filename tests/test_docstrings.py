"""One docstring style in ``herdctl/``: Stable-Baselines3's reST fields (``:param x:``, ``:return:``,
``:raises X:``), never Google-style section headers (``Args:``, ``Returns:``, ``Raises:``, ...).

Docstrings are found with :mod:`ast` (module, class and function docstrings), so a header-like line in code
or in an ordinary string does not count.
"""

from __future__ import annotations

import ast
import re
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
PACKAGE = REPO / "herdctl"

# The section headers of the Google style (Napoleon's list), each alone on its line.
GOOGLE_SECTIONS = (
    "Args",
    "Arguments",
    "Parameters",
    "Params",
    "Keyword Args",
    "Keyword Arguments",
    "Other Parameters",
    "Returns",
    "Return",
    "Yields",
    "Yield",
    "Raises",
    "Warns",
    "Attributes",
    "Methods",
)
HEADER = re.compile(rf"^\s*({'|'.join(GOOGLE_SECTIONS)}):\s*$")


def google_headers(source: str, name: str = "<source>") -> list[str]:
    """``name:line: header`` for every Google-style section header in a docstring of ``source``."""
    found = []
    for node in ast.walk(ast.parse(source, name)):
        if not isinstance(node, (ast.Module, ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef)):
            continue
        doc = ast.get_docstring(node, clean=False)
        if doc is None:
            continue
        first = node.body[0].lineno  # the line the docstring opens on
        for offset, line in enumerate(doc.splitlines()):
            match = HEADER.match(line)
            if match:
                found.append(f"{name}:{first + offset}: {match.group(1)}:")
    return found


def test_no_google_style_section_in_any_docstring() -> None:
    found = [
        hit
        for path in sorted(PACKAGE.rglob("*.py"))
        for hit in google_headers(path.read_text(encoding="utf-8"), str(path.relative_to(REPO)))
    ]
    assert found == [], "Google-style sections; write them as :param x: / :return: / :raises X: fields"


def test_the_check_finds_a_google_section_and_passes_rest_fields() -> None:
    google = '''
def f(x):
    """Double it.

    Args:
        x: a number.

    Returns:
        twice ``x``.
    """
    return 2 * x
'''
    assert google_headers(google) == ["<source>:5: Args:", "<source>:8: Returns:"]
    rest = '''
class A:
    """A thing.

    :param x: a number.
    :return: twice ``x``.
    """

    text = """
    Args:
    """  # a string that is no docstring does not count
'''
    assert google_headers(rest) == []
