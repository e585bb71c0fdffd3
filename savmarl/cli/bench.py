"""``savmarl bench``: simulation speed and memory."""

from __future__ import annotations

import argparse
import json

from savmarl.cli.args import add_scenario_option, weeks_arg
from savmarl.experiments.bench import bench_dict, format_bench, run_bench
from savmarl.scenario import load_scenario


def add_parser(commands: argparse._SubParsersAction) -> None:
    """Add ``bench`` to the ``savmarl`` command."""
    bench = commands.add_parser(
        "bench",
        help="measure simulation speed and memory",
        description="Simulate weeks of a scenario under the stay and random policies and print "
        "trips per second, seconds per simulated week and peak memory.",
    )
    add_scenario_option(bench)
    bench.add_argument("--weeks", type=weeks_arg, default=1, help="weeks per policy")
    bench.add_argument("--json", action="store_true", help="print machine-readable JSON")


def run(args: argparse.Namespace) -> int:
    """Run ``savmarl bench``."""
    result = run_bench(load_scenario(args.scenario), weeks=args.weeks)
    print(json.dumps(bench_dict(result), indent=2) if args.json else format_bench(result))
    return 0
