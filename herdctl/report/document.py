"""The report as a document: sections of text, figures and tables, written as HTML, Markdown and rich.

The HTML file stands alone (figures embedded as base64 PNG); the Markdown twin links the PNG files beside
it. Tables hold formatted text only; the numbers behind them come from the data modules.
"""

from __future__ import annotations

import base64
import html
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

from rich.markup import escape
from rich.table import Table as RichTable


@dataclass(frozen=True)
class Table:
    """A table of text cells.

    :param title: shown above it.
    :param columns: column headings.
    :param rows: one tuple of cells per row, as many as ``columns``.
    :param note: a line shown below it (how to read it, where a number comes from).
    """

    title: str
    columns: tuple[str, ...]
    rows: tuple[tuple[str, ...], ...]
    note: str = ""

    def __post_init__(self) -> None:
        for row in self.rows:
            if len(row) != len(self.columns):
                raise ValueError(
                    f"table {self.title!r}: row {row} has {len(row)} cells for {len(self.columns)} columns"
                )


@dataclass(frozen=True)
class Section:
    """One part of the report.

    :param title: its heading.
    :param text: a paragraph of plain text above the figure.
    :param items: a list of points (notes) below the text.
    :param figure: a PNG written beside the report, or ``None``.
    :param tables: tables below the figure.
    """

    title: str
    text: str = ""
    items: tuple[str, ...] = ()
    figure: Path | None = None
    tables: tuple[Table, ...] = field(default_factory=tuple)


def fmt(value: float | int | None, digits: int = 1) -> str:
    """A number for a table: ``-`` for None or NaN, integers as they are, others with ``digits`` decimals."""
    if value is None:
        return "-"
    if isinstance(value, bool):
        return str(value)
    if isinstance(value, int):
        return str(value)
    if value != value:  # NaN
        return "-"
    return f"{value:.{digits}f}"


def _md_cell(text: str) -> str:
    return text.replace("|", "\\|").replace("\n", " ")


def markdown_table(table: Table) -> str:
    """A GitHub-flavoured Markdown table with its title and note."""
    lines = [f"**{table.title}**", ""]
    lines.append("| " + " | ".join(_md_cell(c) for c in table.columns) + " |")
    lines.append("|" + "|".join("---" for _ in table.columns) + "|")
    lines += ["| " + " | ".join(_md_cell(c) for c in row) + " |" for row in table.rows]
    if table.note:
        lines += ["", f"_{table.note}_"]
    return "\n".join(lines)


def render_markdown(title: str, intro: Sequence[str], sections: Sequence[Section], base: Path) -> str:
    """The Markdown report; figures are linked relative to ``base`` (the report's folder)."""
    parts = [f"# {title}", "", *[f"- {line}" for line in intro], ""]
    for s in sections:
        parts += [f"## {s.title}", ""]
        if s.text:
            parts += [s.text, ""]
        if s.items:
            parts += [*(f"- {_md_cell(item)}" for item in s.items), ""]
        if s.figure is not None:
            parts += [f"![{s.title}]({s.figure.relative_to(base).as_posix()})", ""]
        for t in s.tables:
            parts += [markdown_table(t), ""]
    return "\n".join(parts)


_CSS = """
body { font-family: system-ui, sans-serif; max-width: 1200px; margin: 2em auto; padding: 0 1em; color: #222; }
table { border-collapse: collapse; margin: 0.6em 0 1.2em; font-size: 0.9em; }
th, td { border: 1px solid #ccc; padding: 0.25em 0.6em; text-align: right; }
th { background: #f3f3f3; } td:first-child, th:first-child { text-align: left; }
caption { font-weight: bold; text-align: left; padding-bottom: 0.3em; }
img { max-width: 100%; border: 1px solid #eee; }
.note { color: #555; font-size: 0.85em; margin-top: -0.8em; }
"""


def html_table(table: Table) -> str:
    """An HTML table with a caption and its note."""
    head = "".join(f"<th>{html.escape(c)}</th>" for c in table.columns)
    body = "".join(
        "<tr>" + "".join(f"<td>{html.escape(c)}</td>" for c in row) + "</tr>" for row in table.rows
    )
    note = f'<p class="note">{html.escape(table.note)}</p>' if table.note else ""
    return f"<table><caption>{html.escape(table.title)}</caption><tr>{head}</tr>{body}</table>{note}"


def embedded_png(path: Path, alt: str) -> str:
    """An ``<img>`` holding the PNG at ``path`` as a base64 data URI."""
    data = base64.b64encode(path.read_bytes()).decode("ascii")
    return f'<img alt="{html.escape(alt)}" src="data:image/png;base64,{data}">'


def render_html(title: str, intro: Sequence[str], sections: Sequence[Section]) -> str:
    """The self-contained HTML report: no file or network access is needed to view it."""
    parts = [
        "<!DOCTYPE html>",
        '<html lang="en"><head><meta charset="utf-8">',
        f"<title>{html.escape(title)}</title><style>{_CSS}</style></head><body>",
        f"<h1>{html.escape(title)}</h1>",
        "<ul>" + "".join(f"<li>{html.escape(line)}</li>" for line in intro) + "</ul>",
    ]
    for s in sections:
        parts.append(f"<h2>{html.escape(s.title)}</h2>")
        if s.text:
            parts.append(f"<p>{html.escape(s.text)}</p>")
        if s.items:
            parts.append("<ul>" + "".join(f"<li>{html.escape(item)}</li>" for item in s.items) + "</ul>")
        if s.figure is not None:
            parts.append(embedded_png(s.figure, s.title))
        parts.extend(html_table(t) for t in s.tables)
    parts.append("</body></html>")
    return "\n".join(parts)


def rich_table(table: Table) -> RichTable:
    """The table for a terminal."""
    out = RichTable(title=escape(table.title), caption=escape(table.note) or None, title_justify="left")
    for i, c in enumerate(table.columns):
        out.add_column(escape(c), justify="left" if i == 0 else "right")
    for row in table.rows:
        out.add_row(*(escape(cell) for cell in row))
    return out
