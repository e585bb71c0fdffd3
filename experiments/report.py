"""From saved runs to tables and figures. Everything here reads saved files only.

`collect` gathers the runs' ``weeks.csv`` files into one tidy ``results.csv`` (one row per run
and week, every KPI). `Results` reads that file back, and the plots and tables are computed
from it alone, so a report can be redrawn at any time without rerunning anything.
"""

from __future__ import annotations

import csv
import io
import math
import os
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from savmarl.errors import SavmarlError
from savmarl.experiments.runs import EVALUATION, WEEKS, Arm, read_done, read_weeks_csv
from savmarl.experiments.stats import Estimate, best_of, estimate, improvement
from savmarl.io import write_bytes_atomic, write_csv_atomic
from savmarl.scenario import HOURS_PER_WEEK

IDENTITY = [
    "experiment",
    "scenario",
    "arm",
    "run_id",
    "kind",
    "method",
    "sharing",
    "actions",
    "k",
    "fleet_size",
    "seed",
    "week",
]
KPIS = [
    "reward",
    "paper_reward",
    "total_cost",
    "wait_cost",
    "empty_cost",
    "parking_cost",
    "requests",
    "served",
    "abandoned",
    "served_share",
    "mean_wait_min",
    "empty_km_share",
    "utilisation",
    "trips_per_sav_per_day",
    "epsilon",
    "loss",
]
COLUMNS = IDENTITY + KPIS
"""The columns of ``results.csv``. ``week`` counts from 1, as the study does (``weeks.csv``
counts from 0); ``reward`` is the week's sum of the study's hourly rewards."""
_TEXT = {"experiment", "scenario", "arm", "run_id", "kind", "method", "sharing", "actions"}
_INTEGER = {"k", "fleet_size", "seed", "week", "requests", "served", "abandoned"}
COMPONENTS = [
    ("wait_cost", "waiting"),
    ("empty_cost", "empty driving"),
    ("parking_cost", "parking"),
]


def collect(
    arms: Sequence[Arm], run_dir: str | os.PathLike, path: str | os.PathLike, experiment: str
) -> Path:
    """Write ``results.csv`` at ``path`` from the complete runs of ``arms``, in their order."""
    rows = []
    for arm in arms:
        spec = arm.spec
        done = read_done(spec, run_dir)
        fleet = int(done["fleet_size"])
        for record in read_weeks_csv(Path(run_dir) / spec.run_id / WEEKS):
            days = HOURS_PER_WEEK / 24
            values = {
                "experiment": experiment,
                "scenario": done["scenario_name"],
                "arm": arm.label,
                "run_id": spec.run_id,
                "kind": spec.kind,
                "method": spec.method,
                "sharing": spec.sharing,
                "actions": spec.actions,
                "k": spec.k,
                "fleet_size": fleet,
                "seed": spec.seed,
                "week": record.week + 1,
                **{name: getattr(record, name) for name in KPIS if hasattr(record, name)},
                "served_share": record.served / record.requests if record.requests else 0.0,
                "trips_per_sav_per_day": record.served / fleet / days,
            }
            rows.append([values[name] for name in COLUMNS])
    return write_csv_atomic(path, COLUMNS, rows)


EVAL_IDENTITY = ["experiment", "scenario", "arm", "run_id", "kind", "method", "seed"]
EVAL_KPIS = [
    "after_week", "eval_week", "total_cost", "paper_reward", "reward", "wait_cost",
    "empty_cost", "parking_cost", "requests", "served", "abandoned", "mean_wait_min",
    "empty_km", "empty_km_share", "utilisation", "relocations",
]  # fmt: skip
EVAL_COLUMNS = [*EVAL_IDENTITY, *EVAL_KPIS, "reported"]
"""The columns of an experiment's ``evaluation.csv``: one row per run and evaluation week;
``reported`` is 1 in the rows of the evaluation its run reports, 0 elsewhere."""
_EVAL_INTEGER = {"seed", "after_week", "eval_week", "requests", "served", "abandoned",
                 "relocations", "reported"}  # fmt: skip


def collect_evaluations(
    arms: Sequence[Arm], run_dir: str | os.PathLike, path: str | os.PathLike, experiment: str
) -> Path:
    """Write an experiment's ``evaluation.csv`` at ``path`` from its runs' evaluations."""
    rows = []
    for arm in arms:
        spec = arm.spec
        done = read_done(spec, run_dir)
        source = Path(run_dir) / spec.run_id / EVALUATION
        if not source.exists():  # a run completed before evaluations were recorded
            continue
        with open(source, newline="", encoding="utf-8") as handle:
            mine = list(csv.DictReader(handle))
        # a run completed before runs named their reported evaluation reports its last
        last = max((int(row["after_week"]) for row in mine), default=0)
        reported = int(done.get("reported_after_week", last))
        for row in mine:
            values = {
                "experiment": experiment, "scenario": done["scenario_name"],
                "arm": arm.label, "run_id": spec.run_id, "kind": spec.kind,
                "method": spec.method, "seed": spec.seed,
                **{name: row[name] for name in EVAL_KPIS},
                "reported": int(int(row["after_week"]) == reported),
            }  # fmt: skip
            rows.append([values[name] for name in EVAL_COLUMNS])
    return write_csv_atomic(path, EVAL_COLUMNS, rows)


class Evaluations:
    """The rows of an experiment's ``evaluation.csv``: the headline numbers."""

    def __init__(self, rows: list[dict[str, Any]]) -> None:
        self.rows = rows
        self.arms = list(dict.fromkeys(row["arm"] for row in rows))

    @classmethod
    def read(cls, path: str | os.PathLike) -> Evaluations:
        """Read an ``evaluation.csv`` written by `collect_evaluations` (none: no rows)."""
        if not Path(path).exists():
            return cls([])
        with open(path, newline="", encoding="utf-8") as handle:
            rows = [
                {
                    name: value
                    if name in EVAL_IDENTITY and name != "seed"
                    else (int if name in _EVAL_INTEGER else float)(value)
                    for name, value in row.items()
                }
                for row in csv.DictReader(handle)
            ]
        return cls(rows)

    def reported(self, arm: str, column: str = "total_cost") -> np.ndarray:
        """Per seed (ascending), the column's mean over the weeks of the evaluation each run
        reports: its final one, or the one its validation weeks chose."""
        rows = [row for row in self.rows if row["arm"] == arm]
        values = []
        for seed in sorted({row["seed"] for row in rows}):
            mine = [row for row in rows if row["seed"] == seed]
            if "reported" in mine[0]:
                chosen = [row for row in mine if row["reported"] == 1]
            else:  # written before the column: the final evaluation
                last = max(row["after_week"] for row in mine)
                chosen = [row for row in mine if row["after_week"] == last]
            values.append(np.mean([row[column] for row in chosen]))
        return np.array(values)

    def weeks(self) -> int:
        """Evaluation weeks per evaluation."""
        return len({row["eval_week"] for row in self.rows})


PERFECT_INFORMATION = ("oracle",)
"""Policies that see the coming clients: references, never the best baseline."""


def evaluation_table(
    evaluations: Evaluations, arms: Sequence[str], reference: str | None = None
) -> tuple[str, list[dict[str, Any]]]:
    """The headline table: each arm's final greedy evaluation, mean ± 95% interval over
    seeds of its mean over the evaluation weeks; dollars first.

    Every change is a saving in cost, positive where the arm is cheaper, paired by seed:
    (other - arm) / other x 100 against ``reference`` and against the best baseline (the
    cheapest fixed policy without perfect information, ``stay`` included). Where both ``stay``
    and ``oracle`` were evaluated, "gap closed" is the share of the stay-to-oracle saving the
    arm reaches, (stay - arm) / (stay - oracle) x 100. Arms evaluated but not in ``arms`` (the
    planners of evaluation-only runs) follow them.
    """
    arms = [arm for arm in arms if arm in evaluations.arms]
    arms += [arm for arm in evaluations.arms if arm not in arms]
    kind = {row["arm"]: (row["kind"], row["method"]) for row in evaluations.rows}
    cost = {arm: evaluations.reported(arm) for arm in arms}
    baselines = [
        arm for arm in arms
        if kind[arm][0] == "baseline" and kind[arm][1] not in PERFECT_INFORMATION
    ]  # fmt: skip
    best = min(baselines, key=lambda arm: cost[arm].mean()) if baselines else None
    by_method = {kind[arm][1]: arm for arm in arms if kind[arm][0] == "baseline"}
    stay, oracle = by_method.get("stay"), by_method.get("oracle")
    gap = cost[stay].mean() - cost[oracle].mean() if stay and oracle else 0.0
    comparisons = [(f"vs {reference} (%)", reference)] if reference in cost else []
    if best is not None and best == reference:
        comparisons = [(f"vs {reference}, the best baseline (%)", reference)]
    elif best is not None:
        comparisons.append((f"vs best baseline, {best} (%)", best))

    def saving(arm: str, other: str) -> Estimate | None:
        if arm == other:
            return None
        theirs = cost[other]
        if len(theirs) == 1:  # a policy played once (it draws nothing): the same every seed
            theirs = np.repeat(theirs, len(cost[arm]))
        # a baseline's seeds may be fewer: pair what both have
        return estimate([improvement(-a, -b) for a, b in zip(cost[arm], theirs, strict=False)])

    header = ["method", "cost ($/week)", *[title for title, _ in comparisons]]
    if gap > 0:
        header.append("gap closed, stay to oracle (%)")
    header += ["study reward", "mean wait (min)", "empty km/week", "relocations/week"]
    rows, data = [], []
    for arm in arms:
        savings = {other: saving(arm, other) for _, other in comparisons}
        stats = {
            name: estimate(evaluations.reported(arm, name))
            for name in ("paper_reward", "mean_wait_min", "empty_km", "relocations")
        }
        row = [arm, interval(estimate(cost[arm]), 0)]
        row += [
            "" if value is None else interval(value, 2, sign=True) for value in savings.values()
        ]
        closed = None
        if gap > 0:
            closed = estimate((cost[stay].mean() - cost[arm]) / gap * 100.0)
            row.append(interval(closed, 0))
        row += [
            interval(stats["paper_reward"]),
            interval(stats["mean_wait_min"], 2),
            interval(stats["empty_km"], 0),
            interval(stats["relocations"], 0),
        ]
        rows.append(row)
        data.append(
            {
                "method": arm,
                "kind": kind[arm][0],
                "cost": estimate(cost[arm]).as_dict(),
                **{
                    f"cost_saving_vs_{other}_pct": None if value is None else value.as_dict()
                    for other, value in savings.items()
                },
                "best_baseline": best,
                "stay_to_oracle_gap_closed_pct": None if closed is None else closed.as_dict(),
                **{name: value.as_dict() for name, value in stats.items()},
            }
        )
    return markdown_table(header, rows), data


def evaluation_section(
    evaluations: Evaluations, arms: Sequence[str], reference: str | None = None
) -> tuple[str, list[dict[str, Any]]]:
    """The report's headline section (Markdown) and its JSON, from the evaluation each run
    reports."""
    if not evaluations.rows:
        return "No evaluation was recorded for these runs.\n", []
    table, data = evaluation_table(evaluations, arms, reference)
    text = f"""Every run's final policy, or the one its validation weeks chose where it had some
(greedy for the DQNs, the most probable action or the mean for REINFORCE and PPO, the
baselines as they are), on the same {evaluations.weeks()} evaluation weeks, whose clients no
training or validation week ever sees. Mean ± 95% interval over seeds of each
run's mean over those weeks. Cost is the week's dollars (waiting, empty driving, parking;
lower is better). Savings are paired by seed and positive where the method is cheaper; the
best baseline is the cheapest fixed policy without perfect information, `stay` included.
The study's reward is shown beside the dollars (higher is better) but does not track them.

{table}
"""
    return text, data


class Results:
    """The rows of a ``results.csv``, with the selections the reports need."""

    def __init__(self, rows: list[dict[str, Any]]) -> None:
        self.rows = rows
        self.arms = list(dict.fromkeys(row["arm"] for row in rows))
        """Arm labels in the order the experiment listed them."""

    @classmethod
    def read(cls, path: str | os.PathLike) -> Results:
        """Read a ``results.csv`` written by `collect`."""
        with open(path, newline="", encoding="utf-8") as handle:
            rows = [
                {
                    name: value if name in _TEXT else (int if name in _INTEGER else float)(value)
                    for name, value in row.items()
                }
                for row in csv.DictReader(handle)
            ]
        return cls(rows)

    def of(self, arm: str) -> list[dict[str, Any]]:
        """The rows of one arm."""
        return [row for row in self.rows if row["arm"] == arm]

    def seeds(self, arm: str) -> list[int]:
        """The arm's seeds, ascending."""
        return sorted({row["seed"] for row in self.of(arm)})

    def first(self, arm: str, column: str) -> Any:
        """A column's value in the arm's first row (for the columns that do not vary)."""
        return self.of(arm)[0][column]

    def curves(self, arm: str, column: str = "reward") -> np.ndarray:
        """(seeds, weeks): the column week by week, one row per seed in ascending order."""
        rows = self.of(arm)
        weeks = max(row["week"] for row in rows)
        seeds = self.seeds(arm)
        array = np.full((len(seeds), weeks), np.nan)
        index = {seed: i for i, seed in enumerate(seeds)}
        for row in rows:
            array[index[row["seed"]], row["week"] - 1] = row[column]
        return array

    def final(self, arm: str, column: str = "reward") -> np.ndarray:
        """The last week's value of each seed."""
        return self.curves(arm, column)[:, -1]

    def tail(self, arm: str, column: str = "reward", weeks: int = 10) -> np.ndarray:
        """Each seed's mean over its last ``weeks`` weeks (all of them if fewer)."""
        return self.curves(arm, column)[:, -weeks:].mean(axis=1)


def best_of_first(values: np.ndarray, seeds: int = 2) -> np.ndarray | float:
    """The study's protocol: the best of the first ``seeds`` seeds (week by week for curves)."""
    if values.ndim == 1:
        return float(np.max(values[:seeds]))
    return best_of(values[:seeds])


# ---------------------------------------------------------------------------------- tables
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
    """Per arm: the KPIs averaged over the last ``tail`` weeks, then over seeds."""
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
            if name not in ("epsilon", "loss")
        },
    }
    if len(final) >= best_seeds:
        summary[f"final_week_reward_best_of_{best_seeds}"] = best_of_first(final, best_seeds)
    return summary


# ---------------------------------------------------------------------------------- figures
def _figure_bytes(figure) -> bytes:
    buffer = io.BytesIO()
    # no metadata: the same results draw byte-identical files
    figure.savefig(buffer, format="png", dpi=110, metadata={"Software": None})
    import matplotlib.pyplot as plt

    plt.close(figure)
    return buffer.getvalue()


def _pyplot():
    try:
        import matplotlib
    except ImportError:
        raise SavmarlError("the figures need matplotlib, a dependency of savmarl") from None

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_learning_curves(
    results: Results,
    panels: dict[str, Sequence[str]],
    path: str | os.PathLike,
    *,
    best_seeds: int = 2,
    title: str = "",
) -> Path:
    """One panel per group of arms: the mean weekly reward over seeds with its 95% band, and
    the study's best-of-``best_seeds`` curve dashed."""
    plt = _pyplot()
    columns = min(len(panels), 3)
    rows = math.ceil(len(panels) / columns)
    width = 5.2 if columns == 3 else 6.4
    figure, axes = plt.subplots(
        rows, columns, figsize=(width * columns, 4.0 * rows), squeeze=False, sharey=True
    )
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for ax, (name, arms) in zip(axes.flat, panels.items(), strict=False):
        for i, arm in enumerate(arms):
            colour = colours[i % len(colours)]
            curves = results.curves(arm)
            weeks = np.arange(1, curves.shape[1] + 1)
            stats = [estimate(curves[:, w]) for w in range(curves.shape[1])]
            mean = np.array([s.mean for s in stats])
            half = np.array([s.ci95 for s in stats])
            ax.plot(weeks, mean, color=colour, label=f"{arm} (mean of {curves.shape[0]})")
            if curves.shape[0] > 1:
                ax.fill_between(weeks, mean - half, mean + half, color=colour, alpha=0.15)
            if curves.shape[0] >= best_seeds:
                best = best_of_first(curves, best_seeds)
                ax.plot(
                    weeks,
                    best,
                    color=colour,
                    linestyle="--",
                    linewidth=0.9,
                    label=f"{arm} (best of {best_seeds})",
                )
        ax.set_title(name)
        ax.set_xlabel("training week")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    for ax in axes[:, 0]:
        ax.set_ylabel("training-week reward (higher is better)")
    for ax in list(axes.flat)[len(panels) :]:
        ax.set_visible(False)
    if title:
        figure.suptitle(title)
    figure.tight_layout()
    return write_bytes_atomic(path, _figure_bytes(figure))


def plot_component_costs(
    results: Results,
    arms: Sequence[str],
    path: str | os.PathLike,
    *,
    tail: int,
    labels: Sequence[str] | None = None,
    title: str = "",
) -> Path:
    """Stacked bars of the weekly waiting, empty-driving and parking costs of each arm,
    averaged over its last ``tail`` weeks and its seeds; the whisker is the total's 95%
    interval over seeds."""
    plt = _pyplot()
    figure, ax = plt.subplots(figsize=(max(5.0, 1.1 * len(arms) + 2), 4.2))
    x = np.arange(len(arms))
    bottom = np.zeros(len(arms))
    for column, label in COMPONENTS:
        height = np.array([results.tail(arm, column, tail).mean() for arm in arms])
        ax.bar(x, height, bottom=bottom, label=label, width=0.65)
        bottom += height
    totals = [estimate(results.tail(arm, "total_cost", tail)) for arm in arms]
    errors = np.array([0.0 if math.isnan(t.ci95) else t.ci95 for t in totals])
    ax.errorbar(x, bottom, yerr=errors, fmt="none", ecolor="black", capsize=3, linewidth=0.8)
    ax.set_xticks(x, labels or arms, rotation=30, ha="right", fontsize=8)
    ax.set_ylabel(f"cost per week ($), mean of the last {tail} weeks")
    ax.grid(axis="y", alpha=0.3)
    ax.legend(fontsize=8)
    if title:
        ax.set_title(title)
    figure.tight_layout()
    return write_bytes_atomic(path, _figure_bytes(figure))


def plot_fleet_kpis(
    fleets: Sequence[int],
    kpis: dict[str, Sequence[Estimate]],
    path: str | os.PathLike,
    *,
    targets: dict[str, float] | None = None,
    title: str = "",
) -> Path:
    """One panel per KPI against the fleet size, with 95% intervals over seeds and the
    service targets as horizontal lines."""
    plt = _pyplot()
    columns = 2
    rows = math.ceil(len(kpis) / columns)
    figure, axes = plt.subplots(rows, columns, figsize=(9.5, 3.3 * rows), squeeze=False)
    for ax, (name, values) in zip(axes.flat, kpis.items(), strict=False):
        mean = np.array([v.mean for v in values])
        half = np.array([0.0 if math.isnan(v.ci95) else v.ci95 for v in values])
        ax.errorbar(fleets, mean, yerr=half, marker="o", capsize=3)
        if mean.min() > 0 and mean.max() / mean.min() > 20:
            ax.set_yscale("log")  # waits explode in a fleet that is too small
        if targets and name in targets:
            ax.axhline(targets[name], color="grey", linestyle="--", linewidth=0.9, label="target")
            ax.legend(fontsize=8)
        ax.set_xlabel("fleet size (SAVs)")
        ax.set_ylabel(name)
        ax.grid(alpha=0.3)
    for ax in list(axes.flat)[len(kpis) :]:
        ax.set_visible(False)
    if title:
        figure.suptitle(title)
    figure.tight_layout()
    return write_bytes_atomic(path, _figure_bytes(figure))
