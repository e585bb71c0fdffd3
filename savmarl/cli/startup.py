"""``python -m savmarl.cli.startup``: how long ``savmarl --help`` and every command's ``--help``
take, wall time, each in a fresh process (``make bench-startup``; docs/performance.md).

The commands are read from the parser, so a new command is timed too. The runs go round the
commands in turn, so that a busy spell of the machine spreads over all of them, and the median
of the repeats is reported beside ``import savmarl`` and an empty interpreter for scale.
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import time
from collections.abc import Iterator, Sequence
from pathlib import Path

from savmarl.cli import build_parser
from savmarl.cli.args import Parser, positive_int


def command_paths(parser: argparse.ArgumentParser, prefix: tuple[str, ...] = ()) -> Iterator:
    """Every command of ``parser``, nested ones included, as its words: (), ("scenario",),
    ("scenario", "import"), ..."""
    yield prefix
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                yield from command_paths(sub, (*prefix, name))


def timed_commands() -> list[tuple[str, list[str]]]:
    """(label, argv) of each command to time: every ``--help``, then the references."""
    script = Path(sys.executable).with_name("savmarl")
    savmarl = [str(script)] if script.is_file() else [sys.executable, "-m", "savmarl.cli"]
    helps = [
        (" ".join(["savmarl", *path, "--help"]), [*savmarl, *path, "--help"])
        for path in command_paths(build_parser())
    ]
    return [
        *helps,
        ("python -c 'import savmarl'", [sys.executable, "-c", "import savmarl"]),
        ("python -c 'import savmarl.cli'", [sys.executable, "-c", "import savmarl.cli"]),
        ("python -c pass", [sys.executable, "-c", "pass"]),
    ]


def wall_time(argv: Sequence[str]) -> float:
    """Seconds one run of ``argv`` takes, start to exit."""
    started = time.perf_counter()
    subprocess.run(argv, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, check=True)
    return time.perf_counter() - started


def main(argv: Sequence[str] | None = None) -> int:
    """Time every command's help and print one line per command."""
    parser = Parser(
        prog="python -m savmarl.cli.startup",
        description="Wall time of savmarl --help and of every command's --help.",
    )
    parser.add_argument("--repeat", type=positive_int, default=7, help="runs per command")
    args = parser.parse_args(argv)
    commands = timed_commands()
    times: dict[str, list[float]] = {label: [] for label, _ in commands}
    for _ in range(args.repeat):
        for label, command in commands:
            times[label].append(wall_time(command))
    width = max(len(label) for label in times)
    print(f"{'command':<{width}}  median     min     max  ({args.repeat} runs each)")
    for label, seconds in times.items():
        print(
            f"{label:<{width}}  {statistics.median(seconds):5.3f} s  {min(seconds):5.3f}  "
            f"{max(seconds):5.3f}"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
