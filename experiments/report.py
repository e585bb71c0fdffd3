"""The one report builder: an experiment declares its report, `write_report` builds it.

An experiment declares, in a `ReportSpec`:

- its comparisons: each `Comparison` is one row of the training-weeks tables, an arm measured
  against another, paired by seed (a row whose arm is its own reference is the reference's
  row, its improvements left blank);
- its tables: each `Table` is a list of `Column`s made by `best`, `best_gain`, `mean` and
  `gain` (the best of seeds, its improvement, the mean with its 95% interval over seeds, the
  paired improvement with its interval), on the final training week or the last weeks;
- whom its headline's savings are against (arms, and `BEST_BASELINE` for the best fixed
  policy, whichever it is), the panels of its learning curves and its prose.

From ``results.csv`` and ``evaluation.csv`` alone, `write_report` then writes one layout for
every experiment: the headline (each run's reported evaluation in dollars, its savings against
the declared arms and the share of the stay-to-oracle gap it closes), the declared tables, the
KPI table, the learning curves, the component costs, ``summary.json`` and ``report.md``. For
example, exp2's "every method against imbalance" is::

    ReportSpec(
        experiment="exp2", headline=("imbalance", BEST_BASELINE),
        comparisons=[Comparison(arm, "imbalance", (arm,), {"method": arm}) for arm in labels],
        tables=[Table("honest_table", MEAN_OVER_SEEDS, ("method",), (
            mean("week {week}", "reward"),
            gain("improvement (%)", "improvement_over_imbalance_pct"),
        ))],
        ...
    )

Headers, JSON keys and table titles are templates of ``{week}`` (the final training week),
``{tail}`` (the last weeks averaged), ``{seeds}`` and ``{best}`` (the seeds of the study's
best-of protocol).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np

from savmarl.experiments.figures import plot_component_costs, plot_learning_curves
from savmarl.experiments.headline import BEST_BASELINE, evaluation_section
from savmarl.experiments.results import Evaluations, Results
from savmarl.experiments.stats import estimate, improvement
from savmarl.experiments.tables import (
    arm_summary,
    best_of_first,
    interval,
    kpi_header,
    kpi_rows,
    markdown_table,
    number,
)
from savmarl.io import write_json_atomic, write_text_atomic

STUDY_PROTOCOL = "Training week {week}, the study's protocol (best of seeds 0 and 1)"
"""The title of a table of the study's protocol: the final week, the best of two seeds."""
MEAN_OVER_SEEDS = (
    "Training week {week} and the last {tail} weeks, mean ± 95% interval over {seeds} seeds"
)
"""The title of a table of means over every seed, with their 95% intervals."""

Measure = Literal["best", "best_gain", "mean", "gain"]
Side = Literal["arm", "against"]


@dataclass(frozen=True)
class Comparison:
    """One row of the training-weeks tables: ``arm`` measured against ``against``, paired by
    seed (every arm of a seed sees the same clients). ``arm == against`` is the reference's
    own row: its improvements are left blank in the Markdown (0 in the JSON)."""

    arm: str
    against: str
    labels: tuple[str, ...]
    """The row's first cells in the Markdown table, one per `Table.header` entry."""
    keys: Mapping[str, Any]
    """The same in the JSON: the first fields of the row's object."""


@dataclass(frozen=True)
class Column:
    """One column of a training-weeks table; made by `best`, `best_gain`, `mean`, `gain`."""

    header: str
    """The Markdown header (a template)."""
    key: str
    """The row object's field in ``summary.json`` (a template)."""
    measure: Measure
    side: Side = "arm"
    """Whose weeks `best` and `mean` read: the row's arm or the arm it is measured against."""
    tail: bool = False
    """The mean of each seed's last ``{tail}`` weeks, not its final week."""
    sign: bool = True
    """A + before a positive `best_gain`."""


def best(header: str, key: str, *, side: Side = "arm") -> Column:
    """The study's protocol: the best final-week reward of the first ``{best}`` seeds."""
    return Column(header, key, "best", side)


def best_gain(header: str, key: str, *, sign: bool = True) -> Column:
    """The improvement (%) of the arm's `best` over that of the arm it is measured against."""
    return Column(header, key, "best_gain", sign=sign)


def mean(header: str, key: str, *, side: Side = "arm", tail: bool = False) -> Column:
    """The reward, mean ± 95% interval over seeds."""
    return Column(header, key, "mean", side, tail)


def gain(header: str, key: str, *, tail: bool = False) -> Column:
    """The improvement (%) of the arm over the arm it is measured against, computed per seed,
    then mean ± 95% interval over seeds."""
    return Column(header, key, "gain", tail=tail)


@dataclass(frozen=True)
class Table:
    """One training-weeks table: a row per comparison, a cell per column."""

    key: str
    """Its rows' list in ``summary.json``."""
    title: str
    """Its heading (a template)."""
    header: tuple[str, ...]
    """The headers of the label cells (`Comparison.labels`)."""
    columns: tuple[Column, ...]
    note: str = ""
    """A paragraph under the heading."""


@dataclass(frozen=True)
class ReportSpec:
    """Everything an experiment says about its report; `write_report` does the rest."""

    experiment: str
    title: str
    """The report's heading, a template of ``{scenario}``."""
    comparisons: Sequence[Comparison]
    tables: Sequence[Table]
    panels: Mapping[str, Sequence[str]]
    """The learning curves: a panel per title, of the arms listed."""
    headline: Sequence[str]
    """Whom the headline's savings are against, in order: arm labels, and `BEST_BASELINE` for
    the cheapest fixed policy without perfect information, whichever it is."""
    intro: str
    """The paragraph that opens the training weeks' section."""
    improvement_over: str | None
    """Who ``b`` is in the summary's definition of improvement, (a - b) / |b| x 100 (None:
    each table's row says it)."""
    seeds: int
    weeks: int
    tail: int
    """The last weeks averaged in the tail columns and the KPI table."""
    best_seeds: int
    budget: Mapping[str, Any] = field(default_factory=dict)
    """The summary's budget besides weeks, seeds and the tail."""
    budget_note: str = ""
    """What follows "training weeks per run" in the report's first line."""
    env_note: str = ""
    """The runs' clock and dynamics where they are not the study's hourly weeks (a line of its
    own after the first; `ExperimentArgs.env_note`)."""
    figures: Sequence[tuple[str, str]] = ()
    """``(caption, file name)`` of figures the experiment drew itself beside the report (the
    flow maps), shown after the training figures."""

    def format(self, template: str) -> str:
        """A header, key or title with the budget's numbers in it."""
        return template.format(
            week=self.weeks, tail=self.tail, seeds=self.seeds, best=self.best_seeds
        )


def _cells(
    spec: ReportSpec, results: Results, table: Table, row: Comparison
) -> tuple[list[str], dict[str, Any]]:
    """One row of ``table``: its Markdown cells and its JSON object."""
    cells, data = list(row.labels), dict(row.keys)
    reference = row.arm == row.against  # the reference's own row: no improvement shown

    def weeks(arm: str, tail: bool) -> np.ndarray:
        return results.tail(arm, "reward", spec.tail) if tail else results.final(arm)

    def best_reward(arm: str) -> float:
        return best_of_first(results.final(arm), spec.best_seeds)

    for column in table.columns:
        arm = row.arm if column.side == "arm" else row.against
        if column.measure == "best":
            value = best_reward(arm)
            cell, json = number(value), value
        elif column.measure == "best_gain":
            value = improvement(best_reward(row.arm), best_reward(row.against))
            cell, json = "" if reference else number(value, 2, sign=column.sign), value
        elif column.measure == "mean":
            value = estimate(weeks(arm, column.tail))
            cell, json = interval(value), value.as_dict()
        else:  # gain
            mine, theirs = weeks(row.arm, column.tail), weeks(row.against, column.tail)
            value = estimate([improvement(a, b) for a, b in zip(mine, theirs, strict=True)])
            cell, json = "" if reference else interval(value, 2, sign=True), value.as_dict()
        cells.append(cell)
        data[spec.format(column.key)] = json
    return cells, data


def _section(spec: ReportSpec, results: Results, table: Table) -> tuple[str, list[dict]]:
    """A table's Markdown section and its rows' JSON."""
    rows, data = [], []
    for comparison in spec.comparisons:
        cells, json = _cells(spec, results, table, comparison)
        rows.append(cells)
        data.append(json)
    header = [*table.header, *(spec.format(column.header) for column in table.columns)]
    note = f"{table.note}\n\n" if table.note else ""
    text = f"### {spec.format(table.title)}\n\n{note}"
    text += f"{markdown_table(header, rows, left=len(table.header))}\n\n"
    return text, data


def write_report(spec: ReportSpec, results: Results, out: Path) -> Path:
    """Tables, figures, summary.json and report.md, from ``results.csv`` (the training weeks)
    and ``evaluation.csv`` (the headline: the greedy evaluation each run reports) alone."""
    evaluations = Evaluations.read(out / "evaluation.csv")
    headline, headline_json = evaluation_section(evaluations, results.arms, spec.headline)
    scenario = results.first(results.arms[0], "scenario")
    sections, tables_json = [], {}
    for table in spec.tables:
        text, data = _section(spec, results, table)
        sections.append(text)
        tables_json[table.key] = data

    plot_learning_curves(
        results,
        spec.panels,
        out / "learning_curves.png",
        title=f"{spec.experiment} on {scenario}: training weeks",
    )
    plot_component_costs(results, results.arms, out / "component_costs.png", tail=spec.tail)
    base = f", b = {spec.improvement_over}" if spec.improvement_over else ""
    summary = {
        "experiment": spec.experiment,
        "evaluation": headline_json,
        "scenario": scenario,
        "budget": {
            "weeks": spec.weeks,
            "seeds": spec.seeds,
            **spec.budget,
            "tail_weeks": spec.tail,
        },
        "improvement": f"(a - b) / |b| * 100 of the weekly reward{base}; positive: a is better",
        **tables_json,
        "arms": {arm: arm_summary(results, arm, spec.tail) for arm in results.arms},
    }
    write_json_atomic(out / "summary.json", summary)
    report = f"""# {spec.title.format(scenario=scenario)}

{spec.seeds} seeds x {spec.weeks} training weeks per run{spec.budget_note}.
{f"{chr(10)}{spec.env_note}{chr(10)}" if spec.env_note else ""}
## Evaluation (the headline)

{headline}
## Training weeks

{spec.intro}

{"".join(sections)}### Every KPI, mean of the last {spec.tail} training weeks and the seeds

{markdown_table(kpi_header(results.fares), kpi_rows(results, results.arms, spec.tail))}

![training curves](learning_curves.png)

![component costs](component_costs.png)
{"".join(f"{chr(10)}![{caption}]({name}){chr(10)}" for caption, name in spec.figures)}"""
    return write_text_atomic(out / "report.md", report)


__all__ = [
    "BEST_BASELINE",
    "MEAN_OVER_SEEDS",
    "STUDY_PROTOCOL",
    "Column",
    "Comparison",
    "ReportSpec",
    "Table",
    "best",
    "best_gain",
    "gain",
    "mean",
    "write_report",
]
