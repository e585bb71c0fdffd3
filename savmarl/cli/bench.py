"""``savmarl bench``: simulation speed and memory; ``savmarl bench --import``: import speed."""

from __future__ import annotations

import argparse
import json

from savmarl.cli.args import (
    add_scenario_option,
    episode_steps_arg,
    number_arg,
    step_minutes_arg,
    weeks_arg,
)
from savmarl.scenario import MAX_COUNT, load_scenario


def add_parser(commands: argparse._SubParsersAction) -> None:
    """Add ``bench`` to the ``savmarl`` command."""
    bench = commands.add_parser(
        "bench",
        help="measure simulation or import speed and memory",
        description="Simulate weeks of a scenario under the stay and random policies and print "
        "trips per second, seconds per simulated week and peak memory. With --import, generate "
        "--rows synthetic TLC trip records as CSV and as Parquet and print the records per "
        "second and peak memory of `savmarl scenario import` on one core.",
    )
    add_scenario_option(bench)
    bench.add_argument("--weeks", type=weeks_arg, default=1, help="weeks per policy")
    bench.add_argument(
        "--step-minutes",
        type=step_minutes_arg,
        default=60,
        metavar="MIN",
        help="minutes per simulated step, a divisor of 60 (default 60)",
    )
    bench.add_argument(
        "--episode-steps",
        type=episode_steps_arg,
        metavar="N",
        help="also time episodes of N steps under stay, in the core and in the planner env",
    )
    bench.add_argument(
        "--import", dest="import_", action="store_true", help="measure importing trip records"
    )
    bench.add_argument(
        "--rows",
        type=number_arg(1, integer=True, high=MAX_COUNT),
        default=5_000_000,
        help="records to generate (--import)",
    )
    bench.add_argument(
        "--formats",
        nargs="+",
        choices=("csv", "parquet"),
        default=["csv", "parquet"],
        help="forms to generate and import (--import)",
    )
    bench.add_argument(
        "--dir", metavar="DIR", help="where to write the generated files (--import; default: temp)"
    )
    bench.add_argument("--json", action="store_true", help="print machine-readable JSON")


def run(args: argparse.Namespace) -> int:
    """Run ``savmarl bench``."""
    # the benchmarks load the envs (numba's kernels): only when one runs, not for --help
    from savmarl.experiments.bench import bench_dict, format_bench, run_bench

    if args.import_:
        from savmarl.experiments.import_bench import (
            format_import_bench,
            import_bench_dict,
            run_import_bench,
        )

        timings = run_import_bench(args.rows, tuple(args.formats), args.dir)
        text = json.dumps(import_bench_dict(timings), indent=2)
        print(text if args.json else format_import_bench(timings))
        return 0
    result = run_bench(
        load_scenario(args.scenario),
        weeks=args.weeks,
        step_minutes=args.step_minutes,
        episode_steps=args.episode_steps,
    )
    print(json.dumps(bench_dict(result), indent=2) if args.json else format_bench(result))
    return 0
