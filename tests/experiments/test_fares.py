"""Revenue and profit in the experiments' files and reports: shown for a city with fares,
absent for a city without (whose files and reports read as they always did)."""

from __future__ import annotations

import csv
import dataclasses
from pathlib import Path

import numpy as np
import pytest

from savmarl.envs.core import EnvConfig
from savmarl.experiments.headline import evaluation_table
from savmarl.experiments.results import (
    COLUMNS,
    EvaluationRow,
    Evaluations,
    ResultRow,
    Results,
    episode_days,
    has_fare_columns,
)
from savmarl.experiments.tables import KPI_HEADER, arm_summary, kpi_header, kpi_rows
from savmarl.policies.records import (
    FARE_KPIS,
    WEEK_COLUMNS,
    WeekRecord,
    read_weeks_csv,
    write_weeks_csv,
)

FIXTURES = Path(__file__).resolve().parent / "fixtures"


def header(path: Path) -> list[str]:
    with open(path, newline="") as handle:
        return next(csv.reader(handle))


def test_a_weeks_csv_carries_revenue_and_profit_only_with_fares(tmp_path):
    records = read_weeks_csv(FIXTURES / "weeks.csv")
    with_profit = [dataclasses.replace(r, revenue=1e4, profit=5e3) for r in records]
    plain = write_weeks_csv(tmp_path / "plain.csv", with_profit)
    fares = write_weeks_csv(tmp_path / "fares.csv", with_profit, fares=True)
    assert not set(FARE_KPIS) & set(header(plain))
    assert header(plain)[: len(WEEK_COLUMNS)] == list(WEEK_COLUMNS)
    assert set(FARE_KPIS) <= set(header(fares))
    assert [r.profit for r in read_weeks_csv(fares)] == [5e3, 5e3]
    assert [r.revenue for r in read_weeks_csv(plain)] == [0.0, 0.0]  # absent: no fares
    assert not has_fare_columns(plain) and has_fare_columns(fares)
    # a file written before the columns existed is one without fares
    assert not has_fare_columns(FIXTURES / "results.csv")
    assert not Results.read(FIXTURES / "results.csv").fares


def _results(fares: bool) -> Results:
    zero = {f.name: 0 for f in dataclasses.fields(ResultRow) if f.type in ("int", "float")}
    rows = [
        ResultRow(**{**zero, "experiment": "x", "scenario": "city", "arm": arm, "run_id": arm,
                     "kind": "baseline", "method": arm, "sharing": "centralised",
                     "actions": "all", "k": 0, "seed": seed, "week": 1, "total_cost": 100.0,
                     "revenue": 300.0 + seed, "profit": 150.0, "requests": 10})
        for arm in ("stay", "lp") for seed in (0, 1)
    ]  # fmt: skip
    return Results(rows, fares)


def test_the_kpi_table_shows_revenue_and_profit_beside_the_cost_with_fares():
    plain, fares = _results(False), _results(True)
    assert kpi_header(False)[: len(KPI_HEADER)] == KPI_HEADER
    assert not {"revenue ($)", "profit ($)"} & set(kpi_header(False))
    assert {"revenue ($)", "vehicle time cost ($)", "profit ($)"} <= set(kpi_header(True))
    assert len(kpi_rows(plain, ["stay"], 1)[0]) == len(kpi_header(False))
    row = kpi_rows(fares, ["stay"], 1)[0]
    assert len(row) == len(kpi_header(True))
    assert row[kpi_header(True).index("revenue ($)")] == "300.5"
    assert "profit" not in arm_summary(plain, "stay", 1)["kpis_last_weeks"]
    assert arm_summary(fares, "lp", 1)["kpis_last_weeks"]["profit"] == 150.0


def _evaluations(fares: bool) -> Evaluations:
    zero = {f.name: 0 for f in dataclasses.fields(EvaluationRow) if f.type in ("int", "float")}
    rows = [
        EvaluationRow(**{**zero, "experiment": "x", "scenario": "city", "arm": arm,
                         "run_id": arm, "kind": "baseline", "method": arm, "seed": seed,
                         "after_week": 1, "eval_week": 0, "total_cost": cost + seed,
                         "revenue": 500.0, "profit": 500.0 - cost, "reported": 1})
        for arm, cost in (("stay", 120.0), ("lp", 100.0)) for seed in (0, 1)
    ]  # fmt: skip
    return Evaluations(rows, fares)


def test_the_headline_shows_revenue_and_profit_with_fares():
    text, data = evaluation_table(_evaluations(True), ["stay", "lp"])
    head = text.splitlines()[0]
    assert head.index("cost ($/week)") < head.index("revenue ($/week)")
    assert head.index("revenue ($/week)") < head.index("profit ($/week)")
    lp = next(row for row in data if row["method"] == "lp")
    assert lp["profit"]["mean"] == pytest.approx(400.0)
    text, data = evaluation_table(_evaluations(False), ["stay", "lp"])
    assert "revenue" not in text and "profit" not in data[0]


def test_a_runs_days_follow_its_episode():
    assert episode_days(EnvConfig()) == 7.0
    assert episode_days(EnvConfig(step_minutes=5)) == 7.0
    assert episode_days(EnvConfig(step_minutes=3, episode_steps=20)) == pytest.approx(1 / 24)
    assert episode_days(EnvConfig(step_minutes=30, episode_steps=96)) == 2.0


def test_results_columns_are_the_records_own():
    # every record KPI has its column; those of the profit model are the ones left out
    names = {f.name for f in dataclasses.fields(WeekRecord)}
    assert set(FARE_KPIS) <= names
    assert set(FARE_KPIS) <= set(COLUMNS)
    assert np.all([name in COLUMNS for name in WEEK_COLUMNS if name not in ("week",)])
