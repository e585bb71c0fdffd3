"""The ``savmarl`` command: one module per command group, every shared option in `args`.

Each command module has ``add_parser(commands)`` and ``run(args) -> int``. Every error savmarl
raises on purpose, every operating-system error (a full disk, a read-only folder, a path
through a file) and running out of memory is printed here as one line naming the command,
the file where there is one, and the cause (exit status 2). See docs/reliability.md.
"""

from __future__ import annotations

import errno
import os
import sys
import warnings
from collections.abc import Sequence

from savmarl.cli import bench, experiment, render, scenario, simulate, train, tune
from savmarl.cli.args import Parser
from savmarl.errors import SavmarlError

COMMANDS = {
    "simulate": simulate,
    "render": render,
    "bench": bench,
    "train": train,
    "scenario": scenario,
    "experiment": experiment,
    "tune": tune,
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
            status = COMMANDS[args.command].run(args)
        sys.stdout.flush()  # a full disk under a redirected stdout is reported here, not at exit
        return status
    except SavmarlError as error:
        # one line, whatever a value quoted in the message held
        text = " ".join(str(error).split("\n"))
        print(f"savmarl {args.command}: error: {text}", file=sys.stderr)
        return 2
    except BrokenPipeError:
        # the reader went away (e.g. `| head`): stop quietly, as Unix tools do
        sys.stderr = open(os.devnull, "w")  # noqa: SIM115
        return 0
    except OSError as error:
        print(f"savmarl {args.command}: error: {os_error_text(error)}", file=sys.stderr)
        return 2
    except MemoryError:
        print(
            f"savmarl {args.command}: error: out of memory (the scenario or the options ask for "
            "more memory than this machine has)",
            file=sys.stderr,
        )
        return 2
    except RecursionError:  # a value nested past every reader's depth check: still one line
        print(
            f"savmarl {args.command}: error: a value is nested too deeply to read "
            "(docs/reliability.md: at most 64 levels)",
            file=sys.stderr,
        )
        return 2
    except KeyboardInterrupt:
        print(f"savmarl {args.command}: interrupted", file=sys.stderr)
        return 130


def os_error_text(error: OSError) -> str:
    """One line for an operating-system error: the file or files, the cause, its errno name."""
    cause = error.strerror or type(error).__name__
    if error.errno is not None and error.errno in errno.errorcode:
        cause += f" ({errno.errorcode[error.errno]})"
    files = [str(name) for name in (error.filename, error.filename2) if name is not None]
    if not files:
        text = str(error).strip().splitlines()
        return f"{cause}: {text[0]}" if text and error.strerror is None else cause
    return f"{' -> '.join(files)}: {cause}"
