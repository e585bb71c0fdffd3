"""The ``savmarl`` command: one module per command group, every shared option in `args`.

Each command module has ``add_parser(commands)`` and ``run(args) -> int``. Every error savmarl
raises on purpose is printed here as one line naming the command (exit status 2).
"""

from __future__ import annotations

import os
import sys
import warnings
from collections.abc import Sequence

from savmarl.cli import bench, experiment, scenario, simulate, train
from savmarl.cli.args import Parser
from savmarl.errors import SavmarlError

COMMANDS = {
    "simulate": simulate,
    "bench": bench,
    "train": train,
    "scenario": scenario,
    "experiment": experiment,
}
"""Command name -> its module, in the order ``savmarl --help`` lists them."""


def build_parser() -> Parser:
    """The parser of the whole ``savmarl`` command."""
    parser = Parser(
        prog="savmarl",
        description="Shared autonomous vehicle fleets: simulate, benchmark and inspect scenarios.",
    )
    commands = parser.add_subparsers(dest="command", required=True, parser_class=Parser)
    for module in COMMANDS.values():
        module.add_parser(commands)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``savmarl`` console command."""
    args = build_parser().parse_args(argv)

    def one_line(message, category, filename, lineno, file=None, line=None) -> None:
        print(f"savmarl {args.command}: note: {message}", file=sys.stderr)

    try:
        with warnings.catch_warnings():
            warnings.showwarning = one_line  # a warning is one line too, with no source echoed
            return COMMANDS[args.command].run(args)
    except SavmarlError as error:
        print(f"savmarl {args.command}: error: {error}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"savmarl {args.command}: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        # the reader went away (e.g. `| head`): stop quietly, as Unix tools do
        sys.stderr = open(os.devnull, "w")  # noqa: SIM115
        return 0
