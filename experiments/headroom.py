"""How much relocation could gain on a scenario: ``savmarl scenario headroom NAME``.

Runs ``stay``, the count-moving baselines, ``mpc``, ``flow_mpc`` and the perfect-information
``oracle`` and ``flow_oracle`` on the same weeks (the same env seeds for every policy), solves
the network bound of each seed's episode (``bound``: no policy can cost less on it), and
reports, over seeds:

* each policy's weekly total cost, mean wait, served share and empty km, with 95% intervals;
* the share of ``stay``'s weekly cost that each policy saves, paired by seed, split by cost
  component and into peak and off-peak hours;
* each policy's cost as a share of ``stay``'s, and where it sits between ``stay`` and the best
  reference: the share of the gap from ``stay`` to the better oracle it closes (the field's
  "% of the oracle"), and the share of the gap from ``stay`` to the bound, all paired by seed;
* the off-peak mean wait of ``stay`` against the intra-zone floor: a trip inside one zone is
  the shortest pick-up there is, so no relocation can take the wait below it.

Peak hours are the hours of the week whose expected requests are above the week's upper
quartile; the rest are off-peak. A result is read against the oracle's saving: a learner that
closes half the gap between ``stay`` and ``oracle`` has earned half of the known headroom.
"""

from __future__ import annotations

import io
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from savmarl.envs.planner import action_table
from savmarl.envs.rollout import run_policy
from savmarl.errors import ConfigError
from savmarl.experiments.stats import estimate
from savmarl.policies import PolicyContext, make_policy
from savmarl.scenario import HOURS_PER_DAY, Scenario
from savmarl.sim import HourMetrics
from savmarl.validation import check_integer

POLICIES = (
    "stay", "imbalance", "lp", "lp_surplus", "lp_parking", "mpc", "flow_mpc", "oracle",
    "flow_oracle",
)  # fmt: skip
ORACLES = ("oracle", "flow_oracle")
"""The perfect-information references a policy's gap closed is read against."""
BOUND = "bound"
"""The report's name for the episode's network bound (`savmarl.policies.flow.episode_bound`)."""
COMPONENTS = ("wait_cost", "empty_cost", "parking_cost")
PEAK_QUANTILE = 0.75


@dataclass(frozen=True)
class PolicyRun:
    """One policy's figures per seed: weekly means over the run's weeks."""

    total_cost: list[float]
    components: dict[str, list[float]]
    peak_cost: list[float]
    offpeak_cost: list[float]
    mean_wait_min: list[float]
    offpeak_wait_min: list[float]
    served_share: list[float]
    empty_km: list[float]
    relocations: list[float]


def peak_hours(scenario: Scenario) -> np.ndarray:
    """(168,) bool: the hours whose expected requests are in the week's top quarter.

    Strictly above the quarter's bound, so a city as busy at every hour has no peak.
    """
    per_hour = scenario.demand_per_hour.sum(axis=(1, 2))
    return per_hour > np.quantile(per_hour, PEAK_QUANTILE)


def intra_zone_floor(scenario: Scenario, hours: np.ndarray) -> float:
    """The demand-weighted mean time of a pick-up inside the client's own zone, over ``hours``."""
    of_day = np.flatnonzero(hours) % HOURS_PER_DAY
    origins = scenario.demand_per_hour[np.flatnonzero(hours)].sum(axis=2)  # (h, n)
    inside = np.diagonal(scenario.travel_time_min[of_day], axis1=1, axis2=2)  # (h, n)
    return float((origins * inside).sum() / origins.sum()) if origins.sum() > 0 else 0.0


def _served_mean(hours: list[HourMetrics], pick) -> float:
    chosen = [h for h in hours if pick(h.hour_of_week)]
    served = sum(h.served for h in chosen)
    return sum(h.mean_wait_min * h.served for h in chosen) / served if served else float("nan")


def run_headroom(
    scenario: Scenario,
    *,
    weeks: int = 1,
    seeds: int = 5,
    first_seed: int = 0,
    policies=POLICIES,
    k: int = 4,
    bound: bool = True,
    bound_step_min: int = 20,
    **env: Any,
) -> dict:
    """Every policy on the same weeks; the figures `format_headroom` prints, as a dict.

    Seeds ``first_seed``, ``first_seed + 1``, ... ``first_seed + seeds - 1``. The baselines
    move along each zone's ``k`` nearest zones (every zone in a smaller city). ``bound``: also
    solve each seed's network bound in steps of ``bound_step_min`` minutes (minutes of CPU on
    ``atlanta21``; far more on a city of ``manhattan61``'s size). ``env``: options of the
    planner env every run shares (`savmarl.envs.core.EnvConfig` fields, such as its matching),
    recorded in the report.
    """
    from savmarl.policies.flow import episode_bound

    check_integer("weeks", weeks, 1)
    check_integer("seeds", seeds, 1)
    check_integer("first_seed", first_seed, 0)
    k = min(check_integer("k", k, 1), scenario.n_zones)
    if "stay" not in policies:
        raise ConfigError("policies", list(policies), "a list that includes 'stay'")
    seed_list = list(range(first_seed, first_seed + seeds))
    table = action_table(scenario, "nearest", k)
    peak = peak_hours(scenario)
    runs: dict[str, PolicyRun] = {}
    for name in policies:
        per_seed = PolicyRun([], {c: [] for c in COMPONENTS}, [], [], [], [], [], [], [])
        for seed in seed_list:
            policy = make_policy(name, PolicyContext(scenario, table))
            result = run_policy(scenario, policy, weeks=weeks, seed=seed, k=k, **env)
            hours, summary = result.hours, result.summary
            per_seed.total_cost.append(summary.total_cost / weeks)
            for component in COMPONENTS:
                per_seed.components[component].append(getattr(summary, component) / weeks)
            per_seed.peak_cost.append(
                sum(h.total_cost for h in hours if peak[h.hour_of_week]) / weeks
            )
            per_seed.offpeak_cost.append(
                sum(h.total_cost for h in hours if not peak[h.hour_of_week]) / weeks
            )
            per_seed.mean_wait_min.append(summary.mean_wait_min)
            per_seed.offpeak_wait_min.append(_served_mean(hours, lambda w: not peak[w]))
            per_seed.served_share.append(summary.served_share)
            per_seed.empty_km.append(summary.empty_km / weeks)
            per_seed.relocations.append(summary.relocations / weeks)
        runs[name] = per_seed
    bounds = None
    if bound:
        bounds = [
            episode_bound(scenario, seed, weeks=weeks, step_min=bound_step_min, **env)
            for seed in seed_list
        ]
    report = _report(scenario, weeks, seed_list, runs, peak, bounds)
    if env:
        report["env"] = dict(env)
    return report


def _gap_closed(stay: np.ndarray, cost: np.ndarray, reference: np.ndarray) -> list[float]:
    """Per seed, the share of the stay-to-reference saving that ``cost`` achieves."""
    gap = stay - reference
    return [float(x) for x in np.where(gap > 0, (stay - cost) / np.where(gap > 0, gap, 1), np.nan)]


def _report(scenario, weeks, seed_list, runs, peak, bounds=None) -> dict:
    stay = runs["stay"]
    stay_total = np.array(stay.total_cost)
    rows = {}
    for name, run in runs.items():
        row = {
            "weekly_total_cost": estimate(run.total_cost).as_dict(),
            "mean_wait_min": estimate(run.mean_wait_min).as_dict(),
            "served_share": estimate(run.served_share).as_dict(),
            "weekly_empty_km": estimate(run.empty_km).as_dict(),
            "weekly_relocations": estimate(run.relocations).as_dict(),
            "weekly_total_cost_per_seed": list(run.total_cost),
        }
        # paired by seed: the share of stay's weekly cost saved, in total and by part
        saved = {"total": (stay_total - np.array(run.total_cost)) / stay_total}
        for component in COMPONENTS:
            part = np.array(stay.components[component]) - np.array(run.components[component])
            saved[component] = part / stay_total
        saved["peak_hours"] = (np.array(stay.peak_cost) - np.array(run.peak_cost)) / stay_total
        saved["offpeak_hours"] = (
            np.array(stay.offpeak_cost) - np.array(run.offpeak_cost)
        ) / stay_total
        row["saving_share_of_stay"] = {key: estimate(list(v)).as_dict() for key, v in saved.items()}
        rows[name] = row
    oracles = [runs[name].total_cost for name in ORACLES if name in runs]
    best_oracle = np.min(oracles, axis=0) if oracles else None
    bound_cost = None
    if bounds is not None:
        bound_cost = np.array([b.value for b in bounds]) / weeks
        rows[BOUND] = {
            "weekly_total_cost": estimate(list(bound_cost)).as_dict(),
            "weekly_total_cost_per_seed": list(map(float, bound_cost)),
            "unavoidable_wait_cost_per_seed": [b.unavoidable_wait / weeks for b in bounds],
            "step_min": bounds[0].step_min,
            "solve_seconds_per_seed": [b.seconds for b in bounds],
            "columns": bounds[0].columns,
            "rows": bounds[0].rows,
        }
    for row in rows.values():
        cost = np.array(row["weekly_total_cost_per_seed"])
        row["cost_share_of_stay"] = estimate(list(cost / stay_total)).as_dict()
        if best_oracle is not None:
            closed = _gap_closed(stay_total, cost, best_oracle)
            row["gap_closed_to_best_oracle"] = estimate(closed).as_dict()
        if bound_cost is not None:
            row["gap_closed_to_bound"] = estimate(
                _gap_closed(stay_total, cost, bound_cost)
            ).as_dict()
    return {
        "scenario": scenario.name,
        "fleet_size": scenario.fleet_size,
        "weeks": weeks,
        "seeds": len(seed_list),
        "seed_list": seed_list,
        "references": {"oracles": [n for n in ORACLES if n in runs], "bound": BOUND},
        "peak_hours_per_week": int(peak.sum()),
        "offpeak_wait_min_stay": estimate(stay.offpeak_wait_min).as_dict(),
        "offpeak_intra_zone_floor_min": intra_zone_floor(scenario, ~peak),
        "policies": rows,
    }


def ci_text(e: dict | None, scale: float = 1.0, digits: int = 3) -> str:
    """``mean ± ci95`` of an estimate's dict (`Estimate.as_dict`), times ``scale``; the mean
    alone for one value, and ``-`` for none."""
    if e is None or e["mean"] is None:
        return "-"
    if e["ci95"] is None:
        return f"{e['mean'] * scale:.{digits}f}"
    return f"{e['mean'] * scale:.{digits}f} ± {e['ci95'] * scale:.{digits}f}"


def format_headroom(report: dict) -> str:
    """The report as the command prints it."""
    lines = [
        f"savmarl scenario headroom: {report['scenario']}, {report['fleet_size']:,} SAVs, "
        f"{report['weeks']} week(s) x {report['seeds']} seed(s) "
        f"({_seeds(report['seed_list'])}); mean ± 95% interval over seeds",
        "",
        f"{'policy':<11} {'weekly cost ($M)':>18} {'saves of stay':>16} {'mean wait':>14} "
        f"{'served':>8} {'empty km/week':>15} {'moves/week':>10}",
    ]
    for name, row in report["policies"].items():
        if name == BOUND:
            lines.append(f"{name:<11} {ci_text(row['weekly_total_cost'], 1e-6):>18}")
            continue
        saved = row["saving_share_of_stay"]["total"]
        lines.append(
            f"{name:<11} {ci_text(row['weekly_total_cost'], 1e-6):>18} "
            f"{ci_text(saved, 100, 1) + '%':>16} {ci_text(row['mean_wait_min'], 1, 2):>14} "
            f"{row['served_share']['mean']:>8.2%} {row['weekly_empty_km']['mean']:>15,.0f} "
            f"{row['weekly_relocations']['mean']:>10,.0f}"
        )
    lines += [
        "",
        "against the references, paired by seed (%): cost as a share of stay's; share of the gap "
        "from stay to the better oracle, and to the bound, that the policy closes",
        f"{'policy':<11} {'cost of stay':>16} {'% of the oracle':>16} {'% of the bound':>16}",
    ]
    for name, row in report["policies"].items():
        lines.append(
            f"{name:<11} {ci_text(row['cost_share_of_stay'], 100, 1):>16} "
            f"{ci_text(row.get('gap_closed_to_best_oracle'), 100, 1):>16} "
            f"{ci_text(row.get('gap_closed_to_bound'), 100, 1):>16}"
        )
    if BOUND in report["policies"]:
        row = report["policies"][BOUND]
        lines.append(
            f"bound: the episode's network LP in {row['step_min']}-minute steps "
            f"({row['columns']:,} columns, {row['rows']:,} rows), "
            f"{np.mean(row['solve_seconds_per_seed']):.0f} s of CPU a seed; no policy costs less"
        )
    lines += ["", "share of stay's weekly cost saved, by part (%):"]
    parts = ("wait_cost", "empty_cost", "parking_cost", "peak_hours", "offpeak_hours")
    lines.append(f"{'policy':<11} " + " ".join(f"{p:>16}" for p in parts))
    for name, row in report["policies"].items():
        if name in ("stay", BOUND):
            continue
        saved = row["saving_share_of_stay"]
        lines.append(f"{name:<11} " + " ".join(f"{ci_text(saved[p], 100, 2):>16}" for p in parts))
    lines += [
        "",
        f"peak hours: the {report['peak_hours_per_week']} hours a week whose expected requests "
        "are above the week's upper quartile",
        f"off-peak: stay waits {ci_text(report['offpeak_wait_min_stay'], 1, 2)} min; a pick-up "
        f"inside the client's zone takes {report['offpeak_intra_zone_floor_min']:.2f} min",
    ]
    return "\n".join(lines)


def _seeds(seed_list: list[int]) -> str:
    if len(seed_list) == 1:
        return f"seed {seed_list[0]}"
    return f"seeds {seed_list[0]}-{seed_list[-1]}"


def plot_headroom_cells(
    cells: dict[str, dict], path: str | os.PathLike, *, title: str = ""
) -> Path:
    """Reports of `run_headroom` side by side, one per cell (a matching and a pick-up radius,
    say), named by the keys: each policy's weekly cost, and the share of ``stay``'s cost it
    saves, with their 95% intervals over seeds."""
    from savmarl.io import write_bytes_atomic

    try:
        import matplotlib
    except ImportError:
        raise ConfigError(
            "figure", str(path), "matplotlib installed (a savmarl dependency)"
        ) from None
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import matplotlib.ticker

    names = list(cells)
    policies = [p for p in next(iter(cells.values()))["policies"] if p != BOUND]
    figure, (costs, saved) = plt.subplots(1, 2, figsize=(12.0, 4.4))
    x = np.arange(len(names))
    width = 0.8 / len(policies)
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for k, policy in enumerate(policies):
        rows = [cells[name]["policies"][policy] for name in names]
        offset = x + (k - (len(policies) - 1) / 2) * width

        def bars(ax, key, scale, rows=rows, offset=offset, policy=policy, k=k):
            mean = [scale * _mean(r, key) for r in rows]
            half = [scale * _half(r, key) for r in rows]
            colour = colours[k % len(colours)]  # one colour a policy in both panels
            ax.bar(offset, mean, width, yerr=half, capsize=2, label=policy, color=colour)

        bars(costs, ("weekly_total_cost",), 1e-6)
        if policy != "stay":
            bars(saved, ("saving_share_of_stay", "total"), 100.0)
    costs.set_yscale("log")
    costs.yaxis.set_major_formatter(matplotlib.ticker.ScalarFormatter())
    costs.yaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
    costs.set_ylabel("weekly cost ($M, log scale)")
    saved.set_ylabel("saves of stay's cost (%)")
    saved.axhline(0.0, color="black", linewidth=0.8)
    for ax in (costs, saved):
        ax.set_xticks(x, names, rotation=25, ha="right")
        ax.legend(fontsize=8)
    if title:
        figure.suptitle(title)
    figure.tight_layout()
    buffer = io.BytesIO()
    figure.savefig(buffer, format="png", dpi=110, metadata={"Software": None})
    plt.close(figure)
    return write_bytes_atomic(Path(path), buffer.getvalue())


def _mean(row: dict, key: tuple[str, ...]) -> float:
    for part in key:
        row = row[part]
    return row["mean"]


def _half(row: dict, key: tuple[str, ...]) -> float:
    for part in key:
        row = row[part]
    return row["ci95"] or 0.0


__all__ = [
    "BOUND",
    "ORACLES",
    "POLICIES",
    "format_headroom",
    "intra_zone_floor",
    "peak_hours",
    "plot_headroom_cells",
    "run_headroom",
]
