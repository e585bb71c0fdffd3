"""``savmarl scenario ...``: list, show, validate, import and plot scenarios.

The parsers are added to the ``savmarl`` command by `add_scenario_commands`; `run` executes
one. Errors are `SavmarlError`s, which the ``savmarl`` command prints as one line.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from savmarl.cli.args import (
    Parser,
    add_json_option,
    add_step_options,
    number_arg,
    positive_int,
    scenario_arg,
    weeks_arg,
)
from savmarl.errors import ConfigError
from savmarl.scenario import (
    MAX_COUNT,
    Scenario,
    find_polygons,
    get_builtin,
    list_scenarios,
    load_scenario,
)
from savmarl.scenario.summary import format_summary, scenario_summary


def add_parser(parent: argparse._SubParsersAction) -> None:
    """Add ``scenario`` and its commands (list, show, validate, import, headroom, plot)."""
    scenario = parent.add_parser(
        "scenario",
        help="list, inspect, validate, import and plot scenarios",
        description="List, inspect, validate, import and plot scenarios.",
    )
    commands = scenario.add_subparsers(dest="scenario_command", required=True, parser_class=Parser)
    commands.add_parser(
        "list", help="list the built-in scenarios", description="List the built-in scenarios."
    )
    show = commands.add_parser(
        "show",
        help="summarise a scenario",
        description="Zones, fleet, demand per day of week, peak hour, parking spaces and fees "
        "of a built-in scenario or a scenario folder.",
    )
    show.add_argument("name", metavar="NAME_OR_PATH", type=scenario_arg)
    add_json_option(show)

    validate = commands.add_parser(
        "validate",
        help="check a scenario folder or file",
        description="Check a scenario folder (or its scenario.toml) with every check loading "
        "performs. Prints a one-line summary, or the first problem and exits with status 2.",
    )
    validate.add_argument("path", metavar="PATH", type=scenario_arg)

    imp = commands.add_parser(
        "import",
        help="build a scenario from trip records or an RL4AMOD city file",
        description="Build a scenario from trip records (CSV, CSV.gz or Parquet) and a zone "
        "table, and write it as a scenario folder. Records that cannot be used are counted by "
        "reason and reported. Fleet, parking and costs come from the options, a --config TOML "
        "file, or the defaults in docs/importing.md; options override the file. With "
        "--rl4amod FILE --city NAME, build it from an RL4AMOD city file instead "
        "(docs/scenarios/rl4amod.md).",
    )
    source = imp.add_mutually_exclusive_group(required=True)
    source.add_argument(
        "--trips",
        nargs="+",
        metavar="PATH",
        help="trip-record files, folders (every file in them) or quoted glob patterns such as "
        "'2024/*.parquet'; CSV and Parquet may be mixed",
    )
    source.add_argument(
        "--rl4amod", metavar="FILE", help="an RL4AMOD city file (scenario_CITY.json[.gz])"
    )
    imp.add_argument("--zones", metavar="FILE", help="zone table (CSV), with --trips")
    imp.add_argument(
        "--city", help="with --rl4amod: the city whose calibrated parameters apply, e.g. rome"
    )
    imp.add_argument(
        "--params",
        metavar="FILE",
        help="with --rl4amod: calibrated parameters JSON (default: the shipped RL4AMOD file)",
    )
    imp.add_argument("--out", required=True, metavar="DIR", help="scenario folder to write")
    imp.add_argument(
        "--schema", default="tlc", choices=("tlc", "generic"), help="record columns (default tlc)"
    )
    imp.add_argument("--strict", action="store_true", help="fail on the first unusable record")
    imp.add_argument("--config", metavar="FILE", help="TOML file of import options")
    imp.add_argument("--name", help="scenario name (default: the --out folder's name)")
    # every bound is finite: a huge value would overflow the arrays the importer builds
    imp.add_argument("--fleet-size", type=number_arg(1, integer=True, high=MAX_COUNT), help="SAVs")
    imp.add_argument(
        "--parking-spaces",
        type=number_arg(0, integer=True, high=MAX_COUNT),
        help="spaces per zone",
    )
    imp.add_argument(
        "--parking-fee", type=number_arg(0, high=1e6), help="$ per vehicle-hour in every zone"
    )
    imp.add_argument("--energy-cost-per-km", type=number_arg(0, high=1e6), help="$ per km driven")
    imp.add_argument(
        "--max-wait-min", type=number_arg(0, above=True, high=1e6), help="patience, minutes"
    )
    imp.add_argument(
        "--vot-median", type=number_arg(0, above=True, high=1e6), help="value of time, $/h"
    )
    imp.add_argument(
        "--vot-sigma", type=number_arg(0, high=10), help="value of time log-space spread"
    )
    imp.add_argument(
        "--fallback-speed-kmh",
        type=number_arg(0, above=True, high=1000),
        help="speed where no trip is timed",
    )
    imp.add_argument(
        "--detour-factor", type=number_arg(1, high=10), help="road / straight-line distance"
    )
    imp.add_argument("--arrays", default="npz", choices=("npz", "csv"), help="array file form")
    imp.add_argument(
        "--quiet", action="store_true", help="no progress bar (shown on a terminal otherwise)"
    )
    add_json_option(imp, "print the report as JSON")

    headroom = commands.add_parser(
        "headroom",
        help="what relocation could gain: stay, the baselines, the planners, the oracles, a bound",
        description="Run stay, imbalance, lp, lp_surplus, lp_parking, mpc, flow_mpc and the "
        "perfect-information oracle and flow_oracle on the same weeks, solve each week's "
        "network bound (no policy can cost less), and report each one's weekly cost, wait, "
        "served share and empty km, its cost as a share of stay's, the share of the gap from "
        "stay to the better oracle and to the bound it closes, the share of stay's cost each "
        "saves (by cost component, and in peak and off-peak hours), and stay's off-peak wait "
        "against the intra-zone floor.",
    )
    headroom.add_argument("name", metavar="NAME_OR_PATH", type=scenario_arg)
    headroom.add_argument("--weeks", type=weeks_arg, default=1, help="weeks per run")
    headroom.add_argument("--seeds", type=positive_int, default=5, help="seeds (default 5)")
    headroom.add_argument(
        "--first-seed",
        type=number_arg(0, integer=True, high=MAX_COUNT),
        default=0,
        help="run seeds N, N+1, ... (default 0)",
    )
    headroom.add_argument(
        "--no-bound",
        action="store_true",
        help="skip the network bound (minutes of CPU a seed on atlanta21, far more on larger "
        "cities)",
    )
    headroom.add_argument(
        "--fleet-size",
        type=number_arg(1, integer=True, high=MAX_COUNT),
        help="SAVs (default: the scenario's)",
    )
    add_step_options(headroom)
    add_json_option(headroom)

    plot = commands.add_parser(
        "plot",
        help="draw a map of a scenario's zones",
        description="Draw the zones (polygons where the scenario has them, otherwise centroids) "
        "coloured by trips per day, with parking capacity shown as circles, to a PNG file.",
    )
    plot.add_argument("name", metavar="NAME_OR_PATH", type=scenario_arg)
    plot.add_argument("--out", required=True, metavar="FILE", help="PNG file to write")


def _check_headroom_takes(run_headroom, options: dict) -> None:
    """Refuse, in one line, env options the headroom study does not take as keywords."""
    import inspect

    from savmarl.errors import ConfigError

    parameters = inspect.signature(run_headroom).parameters.values()
    if any(p.kind is inspect.Parameter.VAR_KEYWORD for p in parameters):
        return
    names = {p.name for p in parameters}
    for name, value in options.items():
        if name not in names:
            raise ConfigError(name, value, "its default: scenario headroom runs the study's env")


def run(args: argparse.Namespace) -> int:
    """Run one ``savmarl scenario`` command."""
    command = args.scenario_command
    if command == "list":
        for name in list_scenarios():
            scenario = get_builtin(name)
            print(
                f"{name:<22} {scenario.n_zones:>3} zones  {scenario.fleet_size:>5} SAVs  "
                f"{scenario.trips_per_day()[:5].mean():>8,.0f} trips/weekday"
            )
        return 0
    if command == "show":
        summary = scenario_summary(load_scenario(args.name))
        print(json.dumps(summary, indent=2) if args.json else format_summary(summary))
        return 0
    if command == "validate":
        return _validate(args.path)
    if command == "import":
        return _import(args)
    if command == "headroom":
        from savmarl.experiments.headroom import format_headroom, run_headroom

        scenario = load_scenario(args.name)
        if args.fleet_size is not None:
            scenario = scenario.with_fleet(args.fleet_size)
        from savmarl.cli.args import run_env
        from savmarl.envs.core import EnvConfig

        # the env options the command changes (none: the study's hourly weeks, the call it was)
        options = run_env(args, scenario, EnvConfig()).changed()
        _check_headroom_takes(run_headroom, options)
        report = run_headroom(
            scenario,
            weeks=args.weeks,
            seeds=args.seeds,
            first_seed=args.first_seed,
            bound=not args.no_bound,
            **options,
        )
        print(json.dumps(report, indent=2) if args.json else format_headroom(report))
        return 0
    if command == "plot":
        from savmarl.scenario.plot import plot_scenario

        out = plot_scenario(args.name, args.out)
        print(f"wrote {out}")
        return 0
    raise AssertionError(command)  # argparse allows only the commands above


def _validate(path: str) -> int:
    scenario = load_scenario(path)
    polygons = find_polygons(path)
    print(f"{path}: valid. {_one_line(scenario)}; polygons: {'yes' if polygons else 'none'}")
    return 0


def _one_line(scenario: Scenario) -> str:
    return (
        f"{scenario.name}: {scenario.n_zones} zones, {scenario.fleet_size:,} SAVs, "
        f"{int(scenario.parking_spaces.sum()):,} spaces, "
        f"{scenario.trips_per_day()[:5].mean():,.0f} trips/weekday"
    )


_TRIP_ONLY = (
    "zones", "schema", "strict", "config", "fleet_size", "parking_spaces", "parking_fee",
    "energy_cost_per_km", "max_wait_min", "vot_median", "vot_sigma", "fallback_speed_kmh",
    "detour_factor",
)  # fmt: skip
"""The import options that apply to trip records only (``--schema``'s default aside)."""


def _import(args: argparse.Namespace) -> int:
    if args.rl4amod is not None:
        return _import_rl4amod(args)
    for name in ("city", "params"):
        if getattr(args, name) is not None:
            raise ConfigError(
                f"--{name}", getattr(args, name), "no --city or --params without --rl4amod"
            )
    if args.zones is None:
        raise ConfigError("--zones", None, "a zone table (CSV) with --trips")
    from savmarl.scenario.importer import ImportOptions, import_to_folder

    overrides = {
        "name": args.name,
        "fleet_size": args.fleet_size,
        "parking_spaces": args.parking_spaces,
        "parking_fee_per_hour": args.parking_fee,
        "energy_cost_per_km": args.energy_cost_per_km,
        "max_wait_min": args.max_wait_min,
        "value_of_time_median": args.vot_median,
        "value_of_time_sigma": args.vot_sigma,
        "fallback_speed_kmh": args.fallback_speed_kmh,
        "detour_factor": args.detour_factor,
    }
    if args.config:
        options = ImportOptions.from_config(args.config, **overrides)
        source = args.config
    else:
        options = ImportOptions(**{k: v for k, v in overrides.items() if v is not None})
        source = "command-line options"
    bar = _ProgressBar(enabled=not args.quiet and sys.stderr.isatty())
    try:
        scenario, report = import_to_folder(
            args.trips,
            args.zones,
            args.out,
            schema=args.schema,
            strict=args.strict,
            options=options,
            options_source=source,
            arrays=args.arrays,
            progress=bar.update,
        )
    finally:
        bar.close()
    if args.json:
        print(json.dumps({"out": str(Path(args.out)), "report": report.to_dict()}, indent=2))
    else:
        print(report.format())
        print(f"wrote {args.out}: {_one_line(scenario)}")
    return 0


def _import_rl4amod(args: argparse.Namespace) -> int:
    from savmarl.scenario.rl4amod import import_rl4amod_to_folder

    for name in _TRIP_ONLY:
        value = getattr(args, name)
        if value not in (None, False, "tlc"):
            flag = "--" + name.replace("_", "-")
            raise ConfigError(flag, value, "no trip-record option with --rl4amod")
    if args.city is None:
        raise ConfigError("--city", None, "the city of the --rl4amod file (its parameters' name)")
    imported = import_rl4amod_to_folder(
        args.rl4amod, args.city, args.out, params=args.params, name=args.name, arrays=args.arrays
    )
    scenario = imported.scenario
    hours = ", ".join(f"{h:02d}:00" for h in imported.covered_hours) or "none"
    if args.json:
        report = {
            "out": str(Path(args.out)),
            "name": scenario.name,
            "zones": scenario.n_zones,
            "fleet_size": scenario.fleet_size,
            "covered_hours": list(imported.covered_hours),
            "neighbours": len(imported.neighbours),
            "digest": scenario.content_digest(),
        }
        print(json.dumps(report, indent=2))
    else:
        print(f"RL4AMOD {args.city}: demand in the hours starting {hours}")
        print(f"wrote {args.out}: {_one_line(scenario)}")
    return 0


class _ProgressBar:
    """A tqdm bar over the bytes of the trip files, with records per second; started on the
    first batch, so that an error before any record is read prints nothing else."""

    def __init__(self, enabled: bool) -> None:
        self.enabled = enabled
        self.bar = None
        self.start = time.perf_counter()

    def update(self, records: int, done: int, total: int) -> None:
        if not self.enabled:
            return
        if self.bar is None:
            from tqdm import tqdm

            self.bar = tqdm(
                total=total, unit="B", unit_scale=True, unit_divisor=1024, desc="reading trips",
                file=sys.stderr, dynamic_ncols=True, leave=False,
            )  # fmt: skip
        seconds = max(time.perf_counter() - self.start, 1e-9)
        self.bar.set_postfix_str(f"{records:,} records, {records / seconds:,.0f} records/s", False)
        self.bar.update(done - self.bar.n)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
