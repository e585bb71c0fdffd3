"""The headline of a report: every arm's reported evaluation in dollars, judged against the
arms its experiment names (`BEST_BASELINE` among them) and the stay-to-oracle gap."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from savmarl.experiments.results import Evaluations
from savmarl.experiments.stats import Estimate, estimate, improvement
from savmarl.experiments.tables import interval, markdown_table
from savmarl.policies import POLICIES

PERFECT_INFORMATION = tuple(name for name, entry in POLICIES.items() if entry.perfect_information)
"""Policies that see the coming clients: references, never the best baseline."""


BEST_BASELINE = "best baseline"
"""In a headline's ``against``: the cheapest fixed policy without perfect information
(``stay`` included), whichever it is on these weeks."""


def against_columns(
    against: Sequence[str], cost: dict[str, np.ndarray], best: str | None
) -> dict[str, str]:
    """The arms the headline's savings are against, each with its column's title, in the
    order of ``against``; an arm not evaluated is left out, and the best baseline named
    twice gets one column."""
    columns: dict[str, str] = {}
    for other in against:
        if other == BEST_BASELINE:
            if best is None:
                continue
            if best in columns:  # also named as a reference: one column says both
                columns[best] = f"vs {best}, the best baseline (%)"
            else:
                columns[best] = f"vs best baseline, {best} (%)"
        elif other in cost and other not in columns:
            columns[other] = f"vs {other} (%)"
    return columns


FARE_HEADLINE = {"revenue": "revenue ($/week)", "profit": "profit ($/week)"}
"""The headline's columns beside the cost where the runs had fares: KPI -> title."""


def evaluation_table(
    evaluations: Evaluations, arms: Sequence[str], against: Sequence[str] = (BEST_BASELINE,)
) -> tuple[str, list[dict[str, Any]]]:
    """The headline table: each arm's final greedy evaluation, mean ± 95% interval over
    seeds of its mean over the evaluation weeks; dollars first.

    Every change is a saving in cost, positive where the arm is cheaper, paired by seed:
    (other - arm) / other x 100 against each arm of ``against``, where `BEST_BASELINE` stands
    for the best baseline (the cheapest fixed policy without perfect information, ``stay``
    included). Where ``stay`` and a perfect-information reference (``oracle``,
    ``flow_oracle``) were evaluated, "gap closed" is the share of the saving from stay to the
    cheapest such reference that the arm reaches, (stay - arm) / (stay - oracle) x 100. Arms
    evaluated but not in ``arms`` (the planners of evaluation-only runs) follow them.
    """
    arms = [arm for arm in arms if arm in evaluations.arms]
    arms += [arm for arm in evaluations.arms if arm not in arms]
    kind = {row.arm: (row.kind, row.method) for row in evaluations.rows}
    cost = {arm: evaluations.reported(arm) for arm in arms}
    baselines = [
        arm for arm in arms
        if kind[arm][0] == "baseline" and kind[arm][1] not in PERFECT_INFORMATION
    ]  # fmt: skip
    best = min(baselines, key=lambda arm: cost[arm].mean()) if baselines else None
    by_method = {kind[arm][1]: arm for arm in arms if kind[arm][0] == "baseline"}
    references = [by_method[m] for m in PERFECT_INFORMATION if m in by_method]
    stay = by_method.get("stay")
    oracle = min(references, key=lambda arm: cost[arm].mean()) if references else None
    gap = cost[stay].mean() - cost[oracle].mean() if stay and oracle else 0.0
    comparisons = [(title, other) for other, title in against_columns(against, cost, best).items()]

    def saving(arm: str, other: str) -> Estimate | None:
        if arm == other:
            return None
        theirs = cost[other]
        if len(theirs) == 1:  # a policy played once (it draws nothing): the same every seed
            theirs = np.repeat(theirs, len(cost[arm]))
        # a baseline's seeds may be fewer: pair what both have
        return estimate([improvement(-a, -b) for a, b in zip(cost[arm], theirs, strict=False)])

    # a city with fares: its revenue and profit beside the cost
    fare_columns = FARE_HEADLINE if evaluations.fares else {}
    header = ["method", "cost ($/week)", *fare_columns.values()]
    header += [title for title, _ in comparisons]
    if gap > 0:
        header.append(f"gap closed, stay to {oracle} (%)")
    header += ["study reward", "mean wait (min)", "empty km/week", "relocations/week"]
    rows, data = [], []
    for arm in arms:
        savings = {other: saving(arm, other) for _, other in comparisons}
        stats = {
            name: estimate(evaluations.reported(arm, name))
            for name in ("paper_reward", "mean_wait_min", "empty_km", "relocations")
        }
        fare_stats = {name: estimate(evaluations.reported(arm, name)) for name in fare_columns}
        row = [arm, interval(estimate(cost[arm]), 0)]
        row += [interval(value, 0) for value in fare_stats.values()]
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
                **{name: value.as_dict() for name, value in fare_stats.items()},
                **{
                    f"cost_saving_vs_{other}_pct": None if value is None else value.as_dict()
                    for other, value in savings.items()
                },
                "best_baseline": best,
                "stay_to_oracle_gap_closed_pct": None if closed is None else closed.as_dict(),
                "gap_oracle": oracle if gap > 0 else None,
                **{name: value.as_dict() for name, value in stats.items()},
            }
        )
    return markdown_table(header, rows), data


def evaluation_section(
    evaluations: Evaluations, arms: Sequence[str], against: Sequence[str] = (BEST_BASELINE,)
) -> tuple[str, list[dict[str, Any]]]:
    """The report's headline section (Markdown) and its JSON, from the evaluation each run
    reports."""
    if not evaluations.rows:
        return "No evaluation was recorded for these runs.\n", []
    table, data = evaluation_table(evaluations, arms, against)
    fares = (
        " Revenue is the week's fares of the clients picked up; profit is the revenue less\n"
        "vehicle time, empty driving and parking (higher is better)."
        if evaluations.fares
        else ""
    )
    text = f"""Every run's final policy, or the one its validation weeks chose where it had some
(greedy for the DQNs, the most probable action or the mean for REINFORCE and PPO, the
baselines as they are), on the same {evaluations.weeks()} evaluation weeks, whose clients no
training or validation week ever sees. Mean ± 95% interval over seeds of each
run's mean over those weeks. Cost is the week's dollars (waiting, empty driving, parking;
lower is better). Savings are paired by seed and positive where the method is cheaper; the
best baseline is the cheapest fixed policy without perfect information, `stay` included.
The study's reward is shown beside the dollars (higher is better) but does not track them.{fares}

{table}
"""
    return text, data
