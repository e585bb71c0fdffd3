"""From saved runs to tables and figures: the names the experiments import, by role in
`results` (``results.csv`` and ``evaluation.csv``), `tables`, `headline` and `figures`."""

from __future__ import annotations

from savmarl.experiments.figures import (
    COMPONENTS,
    plot_component_costs,
    plot_fleet_kpis,
    plot_learning_curves,
)
from savmarl.experiments.headline import (
    PERFECT_INFORMATION,
    evaluation_section,
    evaluation_table,
)
from savmarl.experiments.results import (
    COLUMNS,
    EVAL_COLUMNS,
    KPIS,
    Evaluations,
    Results,
    collect,
    collect_evaluations,
)
from savmarl.experiments.tables import (
    KPI_HEADER,
    arm_summary,
    best_of_first,
    interval,
    kpi_rows,
    markdown_table,
    number,
)

__all__ = [
    "COLUMNS", "COMPONENTS", "EVAL_COLUMNS", "KPIS", "KPI_HEADER", "PERFECT_INFORMATION",
    "Evaluations", "Results", "arm_summary", "best_of_first", "collect", "collect_evaluations",
    "evaluation_section", "evaluation_table", "interval", "kpi_rows", "markdown_table", "number",
    "plot_component_costs", "plot_fleet_kpis", "plot_learning_curves",
]  # fmt: skip
