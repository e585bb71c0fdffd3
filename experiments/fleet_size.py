"""Fleet sizing: service and efficiency as the fleet grows, under one policy.

Recipe: for each fleet size on a grid (by default 40% to 200% of the scenario's fleet), place
the fleet in proportion to parking spaces (`Scenario.with_fleet`), run the policy for
``weeks`` independent weeks per seed, and report served share, mean wait, empty-km share and
trips per SAV per day with 95% intervals, and the smallest fleet that meets the service target.

Trips per SAV per day is the quantity behind Fagnant & Kockelman's finding that one SAV
replaces about 11 private cars: divide it by the trips a private car makes a day.

    savmarl experiment fleet-size --out runs/fleet [--policy imbalance] [--fleets 40%,100%,800]
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

from savmarl.errors import ConfigError
from savmarl.experiments.common import NAMES, ExperimentArgs, action_name, prepare, run_arms
from savmarl.io import write_json_atomic, write_text_atomic
from savmarl.policies import POLICIES, list_policies, trained_policies
from savmarl.scenario import Scenario, load_scenario
from savmarl.validation import check_choice
from savmarl.vocabulary import ACTION_KINDS

if TYPE_CHECKING:  # the report's modules and the runs load the envs: imported where used
    from savmarl.experiments.results import Results
    from savmarl.experiments.runs import Arm

QUICK = {"weeks": 1, "seeds": 1, "fleets": ("60%", "100%")}
HELP = "served share, waits and empty km as the fleet grows"
DESCRIPTION = (
    "Served share, mean wait, empty-km share and trips per SAV per day as the fleet grows, "
    "under one policy, and the smallest fleet that meets the service target."
)
DEFAULT_FLEETS = tuple(f"{p}%" for p in range(40, 201, 20))
"""40%, 60%, ..., 200% of the scenario's fleet."""
KPIS = {
    "served_share": "served share",
    "mean_wait_min": "mean wait (min)",
    "empty_km_share": "empty-km share",
    "trips_per_sav_per_day": "trips per SAV per day",
}


@dataclass(frozen=True)
class Args(ExperimentArgs):
    """fleet-size's options."""

    seeds: int = 3
    """Seeds per fleet size: 0, 1, ..., seeds - 1."""
    weeks: int = 4
    """Independent weeks per seed (no learning happens here, so every week is a sample)."""
    policy: str = field(default="imbalance", metadata={"choices": tuple(list_policies())})
    """The policy; a trained one (dqn, ddqn, reinforce) needs --checkpoint."""
    checkpoint: str | None = field(default=None, metadata={"metavar": "FILE"})
    """Trained weights (savmarl train), for a trained policy."""
    fleets: tuple[str, ...] = DEFAULT_FLEETS
    """Fleet sizes: SAVs ("800") or shares of the scenario's fleet ("40%")."""
    target_served: float = field(default=0.99, metadata={"metavar": "SHARE"})
    """Service target: a served share of at least this."""
    target_wait: float = field(default=10.0, metadata={"metavar": "MIN"})
    """Service target: a mean wait of at most this many minutes."""
    actions: str = field(default="nearest", metadata={"choices": ACTION_KINDS})
    """The action space: the k nearest zones, or all zones."""
    k: int = 4
    """Zones per nearest action."""

    def __post_init__(self) -> None:
        super().__post_init__()
        check_choice("policy", self.policy, POLICIES)
        trained = trained_policies()
        if self.policy in trained and self.checkpoint is None:
            raise ConfigError("checkpoint", None, f"a checkpoint for policy {self.policy!r}")
        if self.policy not in trained and self.checkpoint is not None:
            raise ConfigError(
                "checkpoint",
                self.checkpoint,
                f"none: only the trained policies ({', '.join(trained)}) take a checkpoint",
            )
        check_choice("actions", self.actions, ACTION_KINDS)
        if self.tuned:
            raise ConfigError("tuned", True, "no --tuned: fleet-size trains nothing")
        if self.checkpoint is not None and not Path(self.checkpoint).is_file():
            raise ConfigError("checkpoint", self.checkpoint, "an existing checkpoint file")
        if not self.fleets:
            raise ConfigError("fleets", self.fleets, "at least one fleet size")
        if not 0 < self.target_served <= 1:
            raise ConfigError("target_served", self.target_served, "a share in (0, 1]")
        if not self.target_wait > 0:
            raise ConfigError("target_wait", self.target_wait, "a number of minutes > 0")


def resolve_fleets(fleets: tuple[str, ...], base: int, spaces: int) -> list[int]:
    """Fleet sizes in SAVs, ascending and without repeats; "40%" is 40% of ``base``."""
    sizes = set()
    for text in fleets:
        try:
            # a share such as "1e400%" is infinite, and round() of it overflows
            size = round(base * float(text[:-1]) / 100) if text.endswith("%") else int(text)
        except (ValueError, OverflowError):
            raise ConfigError("fleets", text, "a number of SAVs or a percentage") from None
        if not 1 <= size <= spaces:
            raise ConfigError(
                "fleets", text, f"a fleet of 1..{spaces} SAVs (the scenario's parking spaces)"
            )
        sizes.add(size)
    return sorted(sizes)


def build_arms(args: Args, scenario: Scenario) -> list[Arm]:
    """One baseline run per (fleet size, seed)."""
    from savmarl.experiments.runs import Arm, RunSpec, file_sha256

    fleets = resolve_fleets(args.fleets, scenario.fleet_size, int(scenario.parking_spaces.sum()))
    checkpoint = str(Path(args.checkpoint).resolve()) if args.checkpoint else None
    digest = file_sha256(checkpoint) if checkpoint else None
    return [
        Arm(
            f"{fleet} SAVs",
            RunSpec(
                "baseline",
                args.policy,
                env=args.baseline_env(actions=args.actions, k=args.k),
                seed=seed,
                weeks=args.weeks,
                scenario=args.scenario,
                fleet_size=fleet,
                checkpoint=checkpoint,
                checkpoint_sha256=digest,
                baseline_eval_weeks=0,  # its tables read its own weeks
            ),
        )
        for fleet in fleets
        for seed in range(args.seeds)
    ]


def main(args: Args) -> Path:
    """Run the sweep into ``args.out`` and return the path of its report."""
    from savmarl.experiments.results import Results

    out = prepare(args)
    scenario = load_scenario(args.scenario)
    arms = build_arms(args, scenario)
    results = Results.read(run_arms(args, arms, "fleet-size"))
    return write_report(results, args, out, scenario.fleet_size)


def write_report(results: Results, args: Args, out: Path, base: int) -> Path:
    """Tables, figures, summary.json and report.md, from ``results.csv`` alone; ``base`` is
    the scenario's own fleet size."""
    from savmarl.experiments.figures import plot_component_costs, plot_fleet_kpis
    from savmarl.experiments.stats import estimate
    from savmarl.experiments.tables import interval, markdown_table, number

    fleets = [int(results.first(arm, "fleet_size")) for arm in results.arms]
    # weeks are independent episodes under a fixed policy: every (seed, week) is a sample
    samples = lambda arm, column: results.curves(arm, column).ravel()  # noqa: E731
    kpis = {
        name: [estimate(samples(arm, name)) for arm in results.arms]
        for name in [*KPIS, "utilisation", "reward", "total_cost"]
    }
    meets = [
        s.mean >= args.target_served and w.mean <= args.target_wait
        for s, w in zip(kpis["served_share"], kpis["mean_wait_min"], strict=True)
    ]
    smallest = next((f for f, ok in zip(fleets, meets, strict=True) if ok), None)

    rows, fleets_json = [], []
    for i, (arm, fleet) in enumerate(zip(results.arms, fleets, strict=True)):
        rows.append(
            [
                number(fleet, 0),
                f"{fleet / base:.0%}",
                interval(kpis["served_share"][i], 4),
                interval(kpis["mean_wait_min"][i]),
                interval(kpis["empty_km_share"][i], 3),
                interval(kpis["utilisation"][i], 3),
                interval(kpis["trips_per_sav_per_day"][i]),
                interval(kpis["reward"][i]),
                number(kpis["total_cost"][i].mean, 0),
                "yes" if meets[i] else "no",
            ]
        )
        fleets_json.append(
            {
                "fleet_size": fleet,
                "share_of_scenario_fleet": fleet / base,
                "arm": arm,
                "meets_target": meets[i],
                "kpis": {name: values[i].as_dict() for name, values in kpis.items()},
            }
        )

    scenario = results.first(results.arms[0], "scenario")
    policy = NAMES.get(args.policy, args.policy)
    plot_fleet_kpis(
        fleets,
        {KPIS[name]: kpis[name] for name in KPIS},
        out / "fleet_size.png",
        targets={KPIS["served_share"]: args.target_served, KPIS["mean_wait_min"]: args.target_wait},
        title=f"fleet size under {policy} on {scenario}",
    )
    plot_component_costs(results, results.arms, out / "component_costs.png", tail=args.weeks)
    target = f"served share >= {args.target_served:g} and mean wait <= {args.target_wait:g} min"
    summary = {
        "experiment": "fleet-size",
        "scenario": scenario,
        "policy": args.policy,
        "budget": {
            "weeks": args.weeks,
            "seeds": args.seeds,
            "actions": args.actions,
            "k": args.k,
            "scenario_fleet": base,
        },
        "target": {
            "served_share_at_least": args.target_served,
            "mean_wait_min_at_most": args.target_wait,
        },
        "smallest_fleet_meeting_target": smallest,
        "fleets": fleets_json,
    }
    write_json_atomic(out / "summary.json", summary)
    verdict = (
        f"The smallest fleet tried that meets the target is **{smallest:,} SAVs** "
        f"({smallest / base:.0%} of the scenario's {base:,})."
        if smallest is not None
        else "**None of the fleets tried meets the target.**"
    )
    header = [
        "fleet (SAVs)",
        "of scenario fleet",
        "served share",
        "mean wait (min)",
        "empty-km share",
        "utilisation",
        "trips/SAV/day",
        "weekly reward",
        "total cost ($/week)",
        "meets target",
    ]
    samples_per_fleet = args.seeds * args.weeks
    report = f"""# fleet-size: {policy} on "{action_name(args.actions, args.k)}", {scenario}

{args.seeds} seed(s) x {args.weeks} independent week(s) per fleet size; values are means with
95% intervals over those {samples_per_fleet} week(s). The service target is {target}.

{verdict}

{markdown_table(header, rows)}

Trips per SAV per day is the quantity behind Fagnant & Kockelman's finding that one SAV
replaces about 11 private cars: dividing it by the trips a private car makes a day gives the
cars one SAV replaces.

![fleet size](fleet_size.png)

![component costs](component_costs.png)
"""
    return write_text_atomic(out / "report.md", report)
