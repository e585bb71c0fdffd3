"""``savmarl tune``: an Optuna study of one learner's hyperparameters, resumable."""

from __future__ import annotations

import argparse
import tomllib
from typing import Any

from savmarl.cli.args import add_scenario_option, positive_int, seed_arg, weeks_arg
from savmarl.errors import SavmarlError
from savmarl.io import parse_toml
from savmarl.policies.algorithms import ALGORITHM_NAMES
from savmarl.vocabulary import (
    ACTION_KINDS,
    BACKENDS,
    DECISIONS,
    NETWORKS,
    OBSERVATIONS,
    REWARDS,
    SHARING,
)


def add_parser(commands: argparse._SubParsersAction) -> None:
    """Add ``tune`` to the ``savmarl`` command."""
    tune = commands.add_parser(
        "tune",
        help="tune a learner's hyperparameters with Optuna",
        description="Search a learner's hyperparameters with Optuna (TPE sampling, median "
        "pruning on the evaluation cost). Each trial trains for --weeks weeks and is evaluated "
        "greedily on weeks disjoint from its training weeks. --out receives study.db (running "
        "the same command again resumes it), best.toml (the best configuration, [learner] keys "
        "of LearnerConfig), trials.csv, trials.png and trials/. Search spaces: docs/learners.md.",
    )
    tune.add_argument("algorithm", choices=ALGORITHM_NAMES)
    add_scenario_option(tune)
    tune.add_argument("--trials", type=positive_int, default=20, help="trials in all")
    tune.add_argument("--out", required=True, help="study directory")
    tune.add_argument("--weeks", type=weeks_arg, default=20, help="training weeks a trial")
    tune.add_argument("--seed", type=seed_arg, default=0, help="training and sampler seed")
    tune.add_argument("--sharing", default="centralised", choices=SHARING)
    tune.add_argument("--network", default="mlp", choices=NETWORKS, help="PPO's network")
    tune.add_argument("--decision", default="destination", choices=DECISIONS)
    tune.add_argument("--actions", default="nearest", choices=ACTION_KINDS)
    tune.add_argument("--k", type=positive_int, default=4, help="zones per nearest action")
    tune.add_argument(
        "--observation", choices=OBSERVATIONS,
        help="what the learners see (default extended, as savmarl train; study: the study's 3n "
        "state)",
    )  # fmt: skip
    tune.add_argument(
        "--reward", choices=REWARDS,
        help="what the learners learn from (default cost_per_vehicle, as savmarl train; paper: "
        "the study's reward)",
    )  # fmt: skip
    tune.add_argument(
        "--set", dest="fixed", action="append", type=setting_arg, default=[],
        metavar="KEY=VALUE", help="a LearnerConfig value every trial keeps (repeatable; the "
        "value as in TOML: 0.5, true, [64, 64])",
    )  # fmt: skip
    tune.add_argument(
        "--eval-every", type=positive_int, default=5, help="weeks between evaluations"
    )
    tune.add_argument(
        "--eval-weeks", type=positive_int, default=2, help="evaluation weeks per evaluation"
    )
    tune.add_argument("--backend", default="local", choices=BACKENDS)
    tune.add_argument(
        "--workers", type=positive_int, default=1, help="trials at a time (--backend ray)"
    )
    tune.add_argument("--address", default=None, help="a Ray cluster's address (--backend ray)")
    tune.add_argument(
        "--no-tensorboard",
        dest="tensorboard",
        action="store_false",
        help="write no TensorBoard event files (default: OUT/tb/TRIAL/, docs/watching.md)",
    )


def run(args: argparse.Namespace) -> int:
    """Run ``savmarl tune``."""
    from savmarl.experiments.tune import TuneArgs, tune

    options = TuneArgs(
        algorithm=args.algorithm, out=args.out, scenario=args.scenario, trials=args.trials,
        weeks=args.weeks, seed=args.seed, sharing=args.sharing, network=args.network,
        decision=args.decision, eval_every=args.eval_every, eval_weeks=args.eval_weeks,
        backend=args.backend, workers=args.workers, address=args.address,
        actions=args.actions, k=args.k, extra=dict(args.fixed), tensorboard=args.tensorboard,
        **{name: getattr(args, name) for name in ("observation", "reward")
           if getattr(args, name) is not None},  # unset: savmarl train's env
    )  # fmt: skip
    best = tune(options)
    print(f"best configuration: {best}")
    return 0


def setting_arg(text: str) -> tuple[str, Any]:
    """``KEY=VALUE`` with the value read as a TOML value (a bare word is a string)."""
    key, sep, value = text.partition("=")
    if not sep or not key.strip():
        raise argparse.ArgumentTypeError(f"expected KEY=VALUE, got {text!r}")
    try:
        parsed = parse_toml(f"value = {value}", "--set value")["value"]
    except tomllib.TOMLDecodeError:
        parsed = value
    except SavmarlError as error:  # nested too deep
        raise argparse.ArgumentTypeError(str(error)) from None
    if isinstance(parsed, list):
        parsed = tuple(parsed)
    return key.strip(), parsed
