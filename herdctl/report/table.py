"""The per-episode table of an evaluation (``episodes.csv``) as typed NumPy columns.

``episodes.csv`` has one row per episode with the columns of :data:`herdctl.tracking.formats.EPISODE_COLUMNS`.
:func:`read_episodes_csv` checks the header against them, converts each column to its type
(:data:`COLUMN_TYPES`) and names the row and column of any value it cannot read. The report adds two
columns of its own: ``label`` (the controller, or controller and folder when several folders hold the same
controller) and ``source`` (the index of the folder among the report's evaluation inputs).
"""

from __future__ import annotations

import csv
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from herdctl.report.errors import EmptyInputError, ReportInputError
from herdctl.tracking.formats import EPISODE_COLUMNS

_INT_COLUMNS = frozenset(
    {
        "drone_count",
        "episode",
        "steps",
        "collision_step",
        "first_nonzero_step",
        "peak_step",
        "unsafe_drone_steps",
        "unsafe_cow_steps",
        "fragmentation_final",
        "fragmentation_max",
        "convergence_step",
    }
)
_STR_COLUMNS = frozenset({"controller", "ending", "label"})
_BOOL_COLUMNS = frozenset({"collided"})
_TRUE = frozenset({"true", "1", "yes"})
_FALSE = frozenset({"false", "0", "no"})


def column_type(name: str) -> type:
    """The Python type of a column's values: ``str``, ``int``, ``bool`` or (any other column) ``float``."""
    if name in _STR_COLUMNS:
        return str
    if name in _INT_COLUMNS or name == "source":
        return int
    if name in _BOOL_COLUMNS:
        return bool
    return float


COLUMN_TYPES: dict[str, type] = {name: column_type(name) for name in EPISODE_COLUMNS}


@dataclass(frozen=True)
class EpisodeTable:
    """Columns of equal length ``(n,)``: ``str`` columns as object arrays, the others numeric or bool.

    :param columns: column name -> values, one per episode.
    """

    columns: Mapping[str, np.ndarray]

    def __post_init__(self) -> None:
        lengths = {name: len(values) for name, values in self.columns.items()}
        if len(set(lengths.values())) > 1:
            raise ValueError(f"columns of an episode table must have one length, got {lengths}")

    def __len__(self) -> int:
        return len(next(iter(self.columns.values()))) if self.columns else 0

    def __getitem__(self, name: str) -> np.ndarray:
        try:
            return self.columns[name]
        except KeyError:
            raise KeyError(f"no column {name!r}: the table has {', '.join(self.columns)}") from None

    def select(self, mask: np.ndarray) -> EpisodeTable:
        """The rows where the bool ``mask`` ``(n,)`` is true."""
        return EpisodeTable({name: values[mask] for name, values in self.columns.items()})

    def where(self, **equal: Any) -> EpisodeTable:
        """The rows whose columns equal the given values, e.g. ``where(label="cbf", drone_count=8)``."""
        mask = np.ones(len(self), dtype=bool)
        for name, value in equal.items():
            mask &= self[name] == value
        return self.select(mask)

    def with_column(self, name: str, values: Sequence[Any] | np.ndarray) -> EpisodeTable:
        """A copy with column ``name`` set to ``values`` (one per row)."""
        array = np.asarray(values, dtype=object if column_type(name) is str else None)
        return EpisodeTable({**self.columns, name: array})

    def ordered(self, name: str) -> list[Any]:
        """The distinct values of a column: strings in order of first appearance, numbers sorted."""
        values = self[name]
        if column_type(name) is str:
            return list(dict.fromkeys(values.tolist()))
        return sorted(set(values.tolist()))

    def rows(self) -> list[dict[str, Any]]:
        """The table as one dict per row, with plain Python values."""
        names = list(self.columns)
        lists = [self.columns[n].tolist() for n in names]
        return [dict(zip(names, values, strict=True)) for values in zip(*lists, strict=True)]

    @staticmethod
    def concat(tables: Iterable[EpisodeTable]) -> EpisodeTable:
        """The rows of several tables with the same columns, one after another."""
        tables = [t for t in tables if len(t)]
        if not tables:
            return EpisodeTable({})
        names = list(tables[0].columns)
        for t in tables[1:]:
            if list(t.columns) != names:
                raise ValueError(f"tables to join must have the same columns: {names} vs {list(t.columns)}")
        return EpisodeTable({n: np.concatenate([t.columns[n] for t in tables]) for n in names})


def table_from_rows(
    rows: Sequence[Mapping[str, Any]], names: Sequence[str] = EPISODE_COLUMNS
) -> EpisodeTable:
    """An :class:`EpisodeTable` of dict rows (as :func:`herdctl.protocol.episodes.episode_rows` makes)."""
    return EpisodeTable({name: _array(name, [row[name] for row in rows]) for name in names})


def _array(name: str, values: Sequence[Any]) -> np.ndarray:
    """A column's values as an array of its type (:func:`column_type`)."""
    dtype: Any = {str: object, int: np.int64, bool: bool, float: float}[column_type(name)]
    return np.array(values, dtype=dtype)


def _parse(text: str, kind: type, where: str) -> Any:
    if kind is str:
        return text
    value = text.strip()
    if kind is bool:
        low = value.lower()
        if low in _TRUE:
            return True
        if low in _FALSE:
            return False
        raise ReportInputError(f"{where} is {text!r}: expected a boolean (True/False, true/false or 1/0)")
    if kind is int:
        try:
            return int(value)
        except ValueError:
            try:
                number = float(value)
            except ValueError:
                number = float("nan")
            if number.is_integer():
                return int(number)
            raise ReportInputError(f"{where} is {text!r}: expected an integer") from None
    if value == "":
        return float("nan")
    try:
        return float(value)
    except ValueError:
        raise ReportInputError(f"{where} is {text!r}: expected a number (or empty for none)") from None


def read_episodes_csv(path: str | Path) -> EpisodeTable:
    """Read an evaluation's ``episodes.csv``.

    :raises ReportInputError: the file is missing, lacks columns of :data:`EPISODE_COLUMNS`, or holds a value
        that is not of its column's type.
    :raises EmptyInputError: the file has a header and no rows.
    """
    path = Path(path)
    if not path.is_file():
        raise ReportInputError(f"no episode table at {path}: the file does not exist")
    with open(path, newline="", encoding="utf-8") as fh:
        reader = csv.reader(fh)
        header = next(reader, None)
        if header is None:
            raise EmptyInputError(
                f"{path} is empty: expected a header of {', '.join(EPISODE_COLUMNS)} and one row per episode"
            )
        missing = [c for c in EPISODE_COLUMNS if c not in header]
        if missing:
            raise ReportInputError(
                f"{path} lacks the columns {', '.join(missing)}: an episode table has "
                f"{', '.join(EPISODE_COLUMNS)}"
            )
        index = {name: header.index(name) for name in EPISODE_COLUMNS}
        values: dict[str, list[Any]] = {name: [] for name in EPISODE_COLUMNS}
        for line, row in enumerate(reader, start=2):
            if not row:
                continue
            if len(row) != len(header):
                raise ReportInputError(
                    f"{path} line {line} has {len(row)} values: expected {len(header)} (one per column)"
                )
            for name, kind in COLUMN_TYPES.items():
                values[name].append(_parse(row[index[name]], kind, f"{path} line {line} column {name}"))
    if not values[EPISODE_COLUMNS[0]]:
        raise EmptyInputError(
            f"{path} holds no episodes: it has a header and no rows (did the evaluation run?)"
        )
    return EpisodeTable({name: _array(name, column) for name, column in values.items()})
