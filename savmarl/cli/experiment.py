"""``savmarl experiment ...``: exp1, exp2, decentral, fleet-size and rl4amod.

Each command is generated from its experiment's typed ``Args`` dataclass: one option per
field, documented by the field's docstring, so a field added to an experiment is an option at
once. Bad values are `SavmarlError`s, which the ``savmarl`` command prints as one line (exit 2).
"""

from __future__ import annotations

import argparse
import functools
import importlib
import math
import time
from pathlib import Path
from types import ModuleType

from savmarl.cli.args import (
    Parser,
    add_dataclass_options,
    dataclass_values,
    episode_steps_arg,
    number_arg,
    positive_int,
    scenario_arg,
    step_minutes_arg,
    weeks_arg,
)
from savmarl.experiments import EXPERIMENTS
from savmarl.experiments.common import RESUME
from savmarl.scenario import MAX_COUNT

MAX_FLEET_SHARE_PCT = 10_000.0
"""The largest fleet share ``--fleets`` takes: 100 times the scenario's fleet."""


def _fleets(text: str) -> tuple[str, ...]:
    """Comma-separated fleet sizes: SAVs ("800") or shares of the scenario's fleet ("40%").

    Shares are finite percentages in (0, 10000]; sizes are integers in 1..MAX_COUNT.
    """
    parts = tuple(part.strip() for part in text.split(",") if part.strip())
    for part in parts:
        number = part[:-1] if part.endswith("%") else part
        try:
            if part.endswith("%"):
                share = float(number)
                ok = math.isfinite(share) and 0 < share <= MAX_FLEET_SHARE_PCT
            else:
                ok = 1 <= int(number) <= MAX_COUNT
        except ValueError:
            ok = False
        if not ok:
            raise argparse.ArgumentTypeError(
                f"expected fleet sizes such as 600,1000 (1..{MAX_COUNT}) or 40%,100%,160% "
                f"(above 0% and at most {MAX_FLEET_SHARE_PCT:g}%), got {text!r}"
            )
    if not parts:
        raise argparse.ArgumentTypeError("expected at least one fleet size")
    return parts


TYPES = {
    "scenario": scenario_arg,
    "fleets": _fleets,
    "target_served": number_arg(0, above=True, high=1),
    "target_wait": number_arg(0, above=True, high=1e6),
    "k": positive_int,
    "weeks": weeks_arg,
    "step_minutes": step_minutes_arg,
    "episode_steps": episode_steps_arg,
}
"""Argument types of the fields whose annotation alone does not say enough."""


def _module(name: str) -> ModuleType:
    return importlib.import_module(EXPERIMENTS[name])


def _quick_text(quick: dict) -> str:
    parts = [f"{quick['weeks']} week(s)"] if "weeks" in quick else []
    parts.append(f"{quick['seeds']} seed(s)")
    for name in ("fleets", "cities", "policies"):
        if name in quick:
            parts.append(f"{name} " + ",".join(quick[name]))
    return " x ".join(parts)


def add_parser(parent: argparse._SubParsersAction) -> None:
    """Add ``experiment`` and one command per registered experiment to ``savmarl``."""
    experiment = parent.add_parser(
        "experiment",
        help="run the study's experiments and ours: tables, figures and a report",
        description="Run an experiment into --out: results.csv, summary.json, PNG figures "
        "and report.md. Rerunning the same command resumes an interrupted one.",
    )
    commands = experiment.add_subparsers(
        dest="experiment_command", required=True, parser_class=Parser
    )
    for name in EXPERIMENTS:
        module = _module(name)
        commands.add_parser(
            name,
            help=module.HELP,
            description=module.DESCRIPTION + RESUME,
            options=functools.partial(_add_options, module=module),
        )


def _add_options(parser: argparse.ArgumentParser, module: ModuleType) -> None:
    """An experiment's options: added when its command is parsed (`Parser`'s ``options``)."""
    add_dataclass_options(parser, module.Args, TYPES)
    parser.add_argument(
        "--quick",
        action="store_true",
        help=f"small budgets for smoke tests: {_quick_text(module.QUICK)}".replace("%", "%%"),
    )


def build_args(args: argparse.Namespace):  # noqa: ANN201 - one of the experiments' Args
    """The experiment's typed `Args` from parsed options.

    Explicit options win; ``--quick`` fills the budgets left; the experiment's defaults fill
    the rest.
    """
    module = _module(args.experiment_command)
    given = dataclass_values(args, module.Args)
    quick = module.QUICK if args.quick else {}
    return module.Args(**{**quick, **given})


def run(args: argparse.Namespace) -> int:
    """Run one ``savmarl experiment`` command."""
    options = build_args(args)
    started = time.perf_counter()
    report = Path(_module(args.experiment_command).main(options))
    # name what this experiment wrote beside its report, as experiments write different files
    beside = sorted(
        p.name for p in report.parent.iterdir()
        if p.is_file() and p != report and not p.name.startswith(".")
    )  # fmt: skip
    print(
        f"savmarl experiment {args.experiment_command}: done in "
        f"{time.perf_counter() - started:.1f} s; report: {report}"
        + (f" (beside it: {', '.join(beside)})" if beside else "")
    )
    return 0
