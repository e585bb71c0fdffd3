"""The one typed CSV reader: records that grow, and one clear error for a file that is wrong.

The fixtures were written by savmarl before any record grew: ``weeks.csv`` of a run of
``exp2 --quick`` (DQN, seed 0) and the first rows of that experiment's ``results.csv``.
"""

from __future__ import annotations

import dataclasses
import math
import re
from pathlib import Path

import pytest

from savmarl.csv_records import CsvRecordError, read_records
from savmarl.errors import SavmarlError
from savmarl.experiments.results import COLUMNS, ResultRow, Results
from savmarl.policies.records import WeekRecord, read_weeks_csv

FIXTURES = Path(__file__).resolve().parent / "fixtures"


@dataclasses.dataclass(frozen=True)
class GrownWeek(WeekRecord):
    """A week as a later savmarl may record it: one KPI more, with a default."""

    co2_kg: float = math.nan


@dataclasses.dataclass(frozen=True)
class GrownResult(ResultRow):
    co2_kg: float = -1.0


def test_a_weeks_csv_of_today_reads_into_a_grown_record():
    today = read_weeks_csv(FIXTURES / "weeks.csv")
    grown = read_records(FIXTURES / "weeks.csv", GrownWeek)
    assert [record.week for record in grown] == [0, 1]
    assert all(math.isnan(record.co2_kg) for record in grown)  # the default
    for old, new in zip(today, grown, strict=True):
        shared = {f.name: getattr(old, f.name) for f in dataclasses.fields(WeekRecord)}
        assert {name: getattr(new, name) for name in shared} == pytest.approx(shared, nan_ok=True)
    # the exact values written: floats read back bit for bit
    first = (FIXTURES / "weeks.csv").read_text().splitlines()[1].split(",")
    assert repr(today[0].reward) == first[1] and isinstance(today[0].requests, int)


def test_a_results_csv_of_today_reads_into_a_grown_record():
    rows = read_records(FIXTURES / "results.csv", GrownResult)
    assert len(rows) == 4 and {row.co2_kg for row in rows} == {-1.0}
    results = Results.read(FIXTURES / "results.csv")
    assert results.arms == ["imbalance"] and results.seeds("imbalance") == [0, 1]
    for old, new in zip(results.rows, rows, strict=True):
        shared = dataclasses.asdict(old)
        assert list(shared) == COLUMNS
        assert {name: getattr(new, name) for name in shared} == pytest.approx(shared, nan_ok=True)
    assert rows[0].requests == results.rows[0].requests == 195384


def _rewrite(tmp_path: Path, edit) -> Path:
    """The weeks fixture with ``edit`` applied to its lines (lists of cells)."""
    lines = [line.split(",") for line in (FIXTURES / "weeks.csv").read_text().splitlines()]
    edit(lines)
    path = tmp_path / "weeks.csv"
    path.write_text("".join(",".join(cells) + "\n" for cells in lines))
    return path


def test_an_unknown_column_is_refused(tmp_path):
    def extra(lines):
        lines[0].append("co2_kg")
        for cells in lines[1:]:
            cells.append("1.5")

    path = _rewrite(tmp_path, extra)
    with pytest.raises(CsvRecordError, match=re.escape(f"{path}: unknown column 'co2_kg'")):
        read_records(path, WeekRecord)
    assert issubclass(CsvRecordError, SavmarlError)  # one line at the command line
    with pytest.raises(CsvRecordError, match="unknown column 'co2_kg'"):
        read_weeks_csv(path)
    assert read_records(path, GrownWeek)[0].co2_kg == 1.5  # a record that knows it reads it


def test_a_missing_field_without_default_is_refused(tmp_path):
    def drop_loss(lines):
        for cells in lines:
            cells.pop()

    path = _rewrite(tmp_path, drop_loss)
    with pytest.raises(CsvRecordError, match=re.escape(f"{path}: no column 'loss'")):
        read_records(path, WeekRecord)


def test_a_bad_value_names_the_file_row_column_value_and_type(tmp_path):
    def bad(lines):
        lines[2][lines[0].index("served")] = "12.5"

    path = _rewrite(tmp_path, bad)
    expected = f"{path}, row 3, column 'served': got '12.5', expected an integer"
    with pytest.raises(CsvRecordError, match=re.escape(expected)):
        read_records(path, WeekRecord)

    def short(lines):
        lines[1].pop()

    path = _rewrite(tmp_path, short)
    with pytest.raises(CsvRecordError, match=re.escape(f"{path}, row 2: 14 value(s), expected 15")):
        read_records(path, WeekRecord)


def test_an_optional_field_reads_an_empty_cell_as_none(tmp_path):
    @dataclasses.dataclass(frozen=True)
    class Row:
        name: str
        count: int | None = None

    path = tmp_path / "rows.csv"
    path.write_text("name,count\na,3\nb,\n")
    assert read_records(path, Row) == [Row("a", 3), Row("b", None)]
    path.write_text("name\nc\n")  # the column of a defaulted field left out
    assert read_records(path, Row) == [Row("c", None)]
    path.write_text("")
    with pytest.raises(CsvRecordError, match="empty"):
        read_records(path, Row)
