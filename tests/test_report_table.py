"""The per-episode table: reading episodes.csv with its types, and the errors for damaged tables."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pytest

from herdctl.report.errors import EmptyInputError, ReportInputError
from herdctl.report.table import EpisodeTable, read_episodes_csv, table_from_rows
from herdctl.tracking.formats import EPISODE_COLUMNS


def _row(**changes: object) -> dict[str, object]:
    row: dict[str, object] = {name: 0 for name in EPISODE_COLUMNS}
    row.update(controller="learned", drone_count=8, episode=0, ending="time_limit", collided=False)
    row.update(final_effectiveness=87.5, duration_s=60.0, steps=3600)
    row.update(changes)
    return row


def _write(path: Path, rows: list[dict[str, object]], header: list[str] | None = None) -> Path:
    with open(path, "w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=header or list(EPISODE_COLUMNS), extrasaction="ignore")
        writer.writeheader()
        writer.writerows(rows)
    return path


def test_columns_are_read_with_their_types(tmp_path: Path) -> None:
    rows = [_row(episode=3, collided=True, ending="collision"), _row(episode=4, final_effectiveness="nan")]
    table = read_episodes_csv(_write(tmp_path / "episodes.csv", rows))
    assert len(table) == 2
    assert table["episode"].tolist() == [3, 4] and table["episode"].dtype == np.int64
    assert table["collided"].tolist() == [True, False] and table["collided"].dtype == bool
    assert table["final_effectiveness"][0] == 87.5 and np.isnan(table["final_effectiveness"][1])
    assert table["controller"].tolist() == ["learned", "learned"]


def test_extra_columns_are_ignored_and_column_order_does_not_matter(tmp_path: Path) -> None:
    header = ["note", *reversed(EPISODE_COLUMNS)]
    path = _write(tmp_path / "episodes.csv", [{**_row(), "note": "x"}], header)
    table = read_episodes_csv(path)
    assert list(table.columns) == list(EPISODE_COLUMNS) and table["final_effectiveness"][0] == 87.5


def test_missing_columns_are_named(tmp_path: Path) -> None:
    header = [c for c in EPISODE_COLUMNS if c not in ("peak_step", "collided")]
    with pytest.raises(ReportInputError, match="lacks the columns collided, peak_step"):
        read_episodes_csv(_write(tmp_path / "episodes.csv", [_row()], header))


def test_a_bad_value_names_its_line_and_column(tmp_path: Path) -> None:
    path = _write(tmp_path / "episodes.csv", [_row(), _row(episode=1, collided="maybe")])
    with pytest.raises(ReportInputError, match=r"line 3 column collided is 'maybe': expected a boolean"):
        read_episodes_csv(path)
    path = _write(tmp_path / "e2.csv", [_row(steps="12.5")])
    with pytest.raises(ReportInputError, match="column steps is '12.5': expected an integer"):
        read_episodes_csv(path)


def test_a_header_without_rows_is_empty(tmp_path: Path) -> None:
    with pytest.raises(EmptyInputError, match="holds no episodes"):
        read_episodes_csv(_write(tmp_path / "episodes.csv", []))
    (tmp_path / "blank.csv").write_text("")
    with pytest.raises(EmptyInputError, match="is empty"):
        read_episodes_csv(tmp_path / "blank.csv")


def test_where_ordered_and_concat() -> None:
    rows = [
        _row(controller=c, drone_count=k, episode=e) for c in ("rl", "cbf") for k in (8, 4) for e in (0, 1)
    ]
    table = table_from_rows(rows)
    assert table.ordered("controller") == ["rl", "cbf"]  # strings keep their order of appearance
    assert table.ordered("drone_count") == [4, 8]  # numbers are sorted
    assert len(table.where(controller="cbf", drone_count=4)) == 2
    both = EpisodeTable.concat([table.where(controller="rl"), table.where(controller="cbf")])
    assert both["controller"].tolist() == table["controller"].tolist()
    with pytest.raises(ValueError, match="one length"):
        EpisodeTable({"a": np.zeros(2), "b": np.zeros(3)})
