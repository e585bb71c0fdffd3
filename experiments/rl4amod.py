"""RL4AMOD's benchmark on savmarl: each city's baselines as a share of the oracle's profit.

Recipe: for every city, under RL4AMOD's protocol (`savmarl.envs.protocols`: 20 steps of the
city's reference length from its start hour, one step of patience, the profit reward), play
each policy on the same episodes (seeds 0, 1, ...; the same clients for every policy), once
with RL4AMOD's own-zone matching and once with savmarl's radius matching. Report each policy's
profit per episode and, paired by seed, its profit as a share of the best perfect-information
reference's (the field's "% of the oracle"), beside the figures RL4AMOD reports for its own
dynamics.

    savmarl experiment rl4amod --out runs/rl4amod [--cities nyc_brooklyn,rome] [--seeds 5]
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from savmarl.errors import ConfigError
from savmarl.io import read_json, write_json_atomic, write_text_atomic
from savmarl.policies import POLICIES, fixed_policies
from savmarl.validation import check_choice, check_integer
from savmarl.vocabulary import MATCHINGS

CITIES = (
    "nyc_brooklyn", "nyc_man_north", "nyc_man_middle", "nyc_man_south", "chicago",
    "san_francisco", "rome", "shenzhen_baoan", "shenzhen_downtown_east",
    "shenzhen_downtown_west",
)  # fmt: skip
"""RL4AMOD's ten cities that savmarl ships."""
POLICIES_PLAYED = (
    "stay", "equal_distribution", "imbalance", "lp_parking", "mpc", "flow_mpc", "flow_oracle",
)  # fmt: skip
UPSTREAM = {
    "nyc_brooklyn": (48, 86),
    "nyc_man_south": (75, 94),
    "nyc_man_middle": (85, 93),
    "san_francisco": (65, 92),
    "shenzhen_downtown_west": (93, 91),
}
"""RL4AMOD's own figures, with its own dynamics: no rebalancing and equal distribution as a
share of its oracle's profit (%)."""
PROTOCOL = "rl4amod"
CITY_FOLDER = "cities"
"""Where each city's played figures are kept, one JSON file a city."""
MAP_CITY = "nyc_brooklyn"
"""The city whose flow maps the report draws."""

QUICK = {"seeds": 2, "cities": ("nyc_brooklyn", "san_francisco"), "policies": ("stay",
         "equal_distribution", "flow_oracle")}  # fmt: skip
HELP = "RL4AMOD's cities: the baselines as a share of the oracle's profit"
DESCRIPTION = (
    "RL4AMOD's benchmark: on each of its cities, under its protocol, each baseline's profit "
    "as a share of the best perfect-information reference's, with own-zone and radius "
    "matching, beside RL4AMOD's own figures."
)


@dataclass(frozen=True)
class Args:
    """rl4amod's options."""

    out: str = field(metadata={"metavar": "DIR"})
    """The report's folder: results.json, summary.json, report.md and the flow maps."""
    cities: tuple[str, ...] = CITIES
    """The cities (built-in scenario names)."""
    seeds: int = 5
    """Episodes per policy, of seeds first_seed onwards."""
    first_seed: int = 0
    """The first episode's seed."""
    policies: tuple[str, ...] = POLICIES_PLAYED
    """The fixed policies played, a perfect-information reference (flow_oracle) among them."""
    matchings: tuple[str, ...] = ("zone", "radius")
    """The matchings compared: zone (RL4AMOD's) and radius (savmarl's)."""
    progress: bool = True
    """One line per city on stderr."""

    def __post_init__(self) -> None:
        check_integer("seeds", self.seeds, 1, 1000)
        check_integer("first_seed", self.first_seed, 0, 2**32 - 1 - self.seeds)
        for city in self.cities:
            check_choice("cities", city, CITIES)
        fixed = fixed_policies()
        for policy in self.policies:
            check_choice("policies", policy, fixed)
        if not any(POLICIES[p].perfect_information for p in self.policies):
            raise ConfigError(
                "policies", ",".join(self.policies), "a perfect-information reference among "
                "them (flow_oracle), whose profit the others are a share of",
            )  # fmt: skip
        for matching in self.matchings:
            check_choice("matchings", matching, MATCHINGS)
        if not self.cities or not self.matchings:
            raise ConfigError("cities", self.cities, "at least one city and one matching")


def protocol_config(scenario: Any, matching: str) -> Any:
    """RL4AMOD's protocol on ``scenario``, with ``matching`` in place of its own."""
    from savmarl.envs.protocols import apply_protocol

    return apply_protocol(PROTOCOL, scenario).replace(matching=matching)


def play(scenario: Any, policy_name: str, config: Any, seed: int) -> dict[str, float]:
    """One episode of ``policy_name``: its profit and what makes it, per episode."""
    from savmarl.envs.rollout import run_policy
    from savmarl.policies import PolicyContext, make_policy

    context = PolicyContext.of_env(scenario, config)
    run = run_policy(scenario, make_policy(policy_name, context), weeks=None, seed=seed,
                     config=config)  # fmt: skip
    summary = run.summary
    return {
        "profit": summary.profit,
        "revenue": summary.revenue,
        "served_share": summary.served_share,
        "relocations": summary.relocations,
        "total_cost": summary.total_cost,
    }


def shares(rows: list[dict], policies: tuple[str, ...]) -> dict[str, Any]:
    """Per policy, its profit as a share of the best reference's, paired by seed (%)."""
    from savmarl.experiments.stats import estimate

    profit = {
        p: np.array([r["profit"] for r in sorted(rows, key=lambda r: r["seed"])
                     if r["policy"] == p])
        for p in policies
    }  # fmt: skip
    references = [p for p in policies if POLICIES[p].perfect_information]
    best = max(references, key=lambda p: profit[p].mean())
    out = {"reference": best, "profit": {}, "share_pct": {}}
    for p in policies:
        out["profit"][p] = estimate(profit[p]).as_dict()
        with np.errstate(divide="ignore", invalid="ignore"):
            share = 100.0 * profit[p] / profit[best]
        out["share_pct"][p] = estimate(share).as_dict() if np.isfinite(share).all() else None
    return out


def main(args: Args) -> Path:
    """Run the benchmark into ``args.out`` and return the path of its report."""
    import sys

    from savmarl.scenario import get_builtin

    out = Path(args.out)
    (out / CITY_FOLDER).mkdir(parents=True, exist_ok=True)
    seeds = range(args.first_seed, args.first_seed + args.seeds)
    rows, summary = [], {}
    for city in args.cities:
        scenario = get_builtin(city)
        # a city's figures are kept once played: a rerun resumes at the first city missing,
        # and a changed city, policy list or seed range is played again
        key = {"scenario": scenario.content_digest(), "policies": list(args.policies),
               "seeds": list(seeds), "matchings": list(args.matchings)}  # fmt: skip
        path = out / CITY_FOLDER / f"{city}.json"
        kept = read_json(path, "the kept figures of a city") if path.is_file() else None
        if kept is None or kept.get("key") != key:
            kept = {"key": key, "rows": [], "summary": {}}
            for matching in args.matchings:
                config = protocol_config(scenario, matching)
                mine = [
                    {"city": city, "matching": matching, "policy": policy, "seed": seed,
                     **play(scenario, policy, config, seed)}
                    for policy in args.policies
                    for seed in seeds
                ]  # fmt: skip
                kept["rows"] += mine
                kept["summary"][matching] = shares(mine, args.policies)
            write_json_atomic(path, kept)
        rows += kept["rows"]
        summary[city] = kept["summary"]
        if args.progress:
            print(f"rl4amod: {city} done", file=sys.stderr)
    write_json_atomic(out / "results.json", {"rows": rows})
    write_json_atomic(out / "summary.json", summary)
    figure = _maps(args, out)
    return write_text_atomic(out / "report.md", _report(args, summary, figure))


def _maps(args: Args, out: Path) -> str | None:
    """The flow maps of the map city under its protocol: stay, equal distribution and the
    reference, on the first seed's episode."""
    from savmarl.envs.rollout import run_seeds
    from savmarl.experiments.flowmaps import plot_flow_maps, tally_flows
    from savmarl.scenario import get_builtin

    if MAP_CITY not in args.cities:
        return None
    scenario = get_builtin(MAP_CITY)
    config = protocol_config(scenario, "zone")
    shown = [p for p in ("stay", "equal_distribution", "flow_oracle") if p in args.policies]
    panels = [(p, tally_flows(scenario, p, config, run_seeds(args.first_seed))) for p in shown]
    name = "flow_maps.png"
    plot_flow_maps(
        scenario, panels, out / name,
        title=f"{MAP_CITY}, RL4AMOD's protocol, seed {args.first_seed}",
    )  # fmt: skip
    return name


def _report(args: Args, summary: dict, figure: str | None) -> str:
    from savmarl.experiments.headroom import ci_text
    from savmarl.experiments.tables import markdown_table

    def _cell(value: dict | None) -> str:
        return ci_text(value, digits=0)

    others = [p for p in args.policies if not POLICIES[p].perfect_information]
    sections = []
    for matching in args.matchings:
        header = ["city", "reference", "reference's profit ($/episode)"]
        header += [f"{p} (% of it)" for p in others]
        header += ["best played", "RL4AMOD: no rebalancing (%)", "RL4AMOD: equal distribution (%)"]
        rows = []
        for city in args.cities:
            cell = summary[city][matching]
            reference = cell["reference"]
            upstream = UPSTREAM.get(city)
            # the reference is no optimum: where a baseline earns more, the table says so
            top = max(args.policies, key=lambda p: cell["profit"][p]["mean"])
            rows.append(
                [city, reference, _cell(cell["profit"][reference])]
                + [_cell(cell["share_pct"][p]) for p in others]
                + [top]
                + (["", ""] if upstream is None else [str(upstream[0]), str(upstream[1])])
            )
        sections.append(f"## {matching} matching\n\n{markdown_table(header, rows, left=2)}\n\n")
    seeds = f"seeds {args.first_seed}-{args.first_seed + args.seeds - 1}"
    text = f"""# RL4AMOD's cities: the baselines as a share of the oracle's profit

Each city under RL4AMOD's protocol (20 steps of its reference length from its start hour, one
step of patience, the profit reward: fares less vehicle time), {seeds}, every policy on the
same clients. A policy's share is its episode profit over the reference's on the same seed,
then mean ± 95% interval over seeds. The reference is the best perfect-information planner
played; it is no optimum, and "best played" names the policy with the highest mean profit.
RL4AMOD's columns are its own figures with its own dynamics, for comparison.

{"".join(sections)}"""
    if figure:
        text += f"\n![flow maps of {MAP_CITY}]({figure})\n"
    return text
