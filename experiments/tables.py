"""The report's cells and tables: numbers, intervals, Markdown tables and the KPI table."""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from typing import Any

import numpy as np

from savmarl.experiments.results import KPIS, Results
from savmarl.experiments.stats import Estimate, best_of, estimate
from savmarl.policies.records import FARE_KPIS, carried_kpis
from savmarl.sim.metrics import REPORT, Kpi, kpis_of


def best_of_first(values: np.ndarray, seeds: int = 2) -> np.ndarray | float:
    """The study's protocol: the best of the first ``seeds`` seeds (week by week for curves)."""
    if values.ndim == 1:
        return float(np.max(values[:seeds]))
    return best_of(values[:seeds])


def markdown_table(header: Sequence[str], rows: Iterable[Sequence[Any]], left: int = 1) -> str:
    """A GitHub-flavoured Markdown table: the first ``left`` columns (labels) left-aligned,
    the numbers right-aligned."""
    lines = [
        "| " + " | ".join(header) + " |",
        "|" + "|".join([":---"] * left + ["---:"] * (len(header) - left)) + "|",
    ]
    lines += ["| " + " | ".join(str(cell) for cell in row) + " |" for row in rows]
    return "\n".join(lines)


def number(value: float, digits: int = 1, *, sign: bool = False) -> str:
    """A number with thousands separators; n/a for nan."""
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "n/a"
    return f"{value:{'+' if sign else ''},.{digits}f}"


def interval(value: Estimate, digits: int = 1, *, sign: bool = False) -> str:
    """``mean ± half-width`` (the half-width of the 95% interval), or the mean alone."""
    if math.isnan(value.ci95):
        return number(value.mean, digits, sign=sign)
    return f"{number(value.mean, digits, sign=sign)} ± {number(value.ci95, digits)}"


def kpi_rows(results: Results, arms: Sequence[str], tail: int) -> list[list[str]]:
    """Per arm: the KPIs averaged over the last ``tail`` weeks, then over seeds (revenue and
    profit where the results have them, `Results.fares`)."""
    later = later_kpis(results.fares)
    rows = []
    for arm in arms:
        mean = {name: float(results.tail(arm, name, tail).mean()) for name in KPIS}
        rows.append(
            [
                arm,
                number(mean["reward"]),
                f"{mean['served_share']:.2%}",
                number(mean["mean_wait_min"]),
                f"{mean['empty_km_share']:.1%}",
                f"{mean['utilisation']:.1%}",
                number(mean["trips_per_sav_per_day"]),
                number(mean["wait_cost"], 0),
                number(mean["empty_cost"], 0),
                number(mean["parking_cost"], 0),
                number(mean["total_cost"], 0),
                *(number(mean[kpi.name]) for kpi in later),
            ]
        )
    return rows


KPI_HEADER = [
    "arm",
    "weekly reward",
    "served",
    "mean wait (min)",
    "empty km",
    "utilisation",
    "trips/SAV/day",
    "wait cost ($)",
    "empty-driving cost ($)",
    "parking cost ($)",
    "total cost ($)",
]
TABLED = (
    *("reward", "served_share", "mean_wait_min", "empty_km_share", "utilisation"),
    *("trips_per_sav_per_day", "wait_cost", "empty_cost", "parking_cost", "total_cost"),
)
"""The KPI table's columns above, in ``results.csv``'s names."""
LATER_KPIS = tuple(
    kpi for kpi in kpis_of(REPORT, carried_kpis()) if kpi.name in KPIS and kpi.name not in TABLED
)
"""The KPIs declared for reports (`savmarl.sim.metrics.KPIS`) after the table's columns were
fixed, which ``results.csv`` carries: each is one more column, after them."""


def later_kpis(fares: bool) -> tuple[Kpi, ...]:
    """`LATER_KPIS`, the revenue and profit KPIs (`FARE_KPIS`) only with ``fares``."""
    return tuple(kpi for kpi in LATER_KPIS if fares or kpi.name not in FARE_KPIS)


def kpi_label(kpi: Kpi) -> str:
    """A later KPI's column title: its shown label, else its name (with its unit for the
    revenue and profit KPIs, as the table's dollars have theirs)."""
    if kpi.shown:
        return kpi.shown[0]
    if kpi.name in FARE_KPIS:
        return f"{kpi.name.replace('_', ' ')} ({kpi.unit})"
    return kpi.name


def kpi_header(fares: bool = False) -> list[str]:
    """The KPI table's header: `KPI_HEADER`'s columns, then the later KPIs' (`later_kpis`)."""
    return [*KPI_HEADER, *(kpi_label(kpi) for kpi in later_kpis(fares))]


def arm_summary(results: Results, arm: str, tail: int, best_seeds: int = 2) -> dict[str, Any]:
    """The JSON summary of one arm: final week, last weeks, best of seeds and mean KPIs."""
    final = results.final(arm)
    summary: dict[str, Any] = {
        "seeds": results.seeds(arm),
        "weeks": int(results.curves(arm).shape[1]),
        "final_week_reward": estimate(final).as_dict(),
        f"last_{tail}_weeks_reward": estimate(results.tail(arm, "reward", tail)).as_dict(),
        "kpis_last_weeks": {
            name: float(results.tail(arm, name, tail).mean())
            for name in KPIS
            if name not in ("epsilon", "loss") and (results.fares or name not in FARE_KPIS)
        },
    }
    if len(final) >= best_seeds:
        summary[f"final_week_reward_best_of_{best_seeds}"] = best_of_first(final, best_seeds)
    return summary
