"""``savmarl train``: train a learner week by week, resumably."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING

from savmarl.cli.args import (
    add_scenario_option,
    add_settings_options,
    add_step_options,
    positive_int,
    seed_arg,
    step_values,
    weeks_arg,
)
from savmarl.errors import ConfigError
from savmarl.io import (
    locked_folder,
    make_folder,
    remove_stale_temporaries,
    write_json_atomic,
)
from savmarl.policies.algorithms import ALGORITHM_NAMES, ALGORITHMS, check_own_fields
from savmarl.scenario import load_scenario
from savmarl.vocabulary import ACTION_KINDS, DECISIONS, NETWORKS, REWARDS, SHARING

if TYPE_CHECKING:  # the envs load numba's kernels: imported when training starts
    from savmarl.envs.core import EnvConfig
    from savmarl.policies.config import LearnerConfig


PROGRESS = "progress.log"
"""The run's append-only log in --out: one line a week, for ``tail -f``."""
LABELS = [entry.label for entry in ALGORITHMS.values()]
"""The learners ``savmarl train`` trains, by their labels."""


def add_parser(commands: argparse._SubParsersAction) -> None:
    """Add ``train`` to the ``savmarl`` command."""
    train = commands.add_parser(
        "train",
        help=f"train {', '.join(LABELS[:-1])} or {LABELS[-1]}",
        description="Train a learner week by week. Outputs go to --out: checkpoint.pt (resumed "
        "when the same command runs again), weeks.csv (training weeks), evaluation.csv (the "
        "greedy policy on the fixed evaluation weeks, every eval_every weeks and at the end), "
        "validation.csv (with learner.validation_weeks: the weeks the reported network is "
        "chosen on), config.json, progress.log (one line a week, appended: tail -f it) and tb/ "
        "(TensorBoard event files: tensorboard --logdir OUT). "
        "The empty .lock file stays: it is the folder's lock, held only while a run is in it.",
    )
    train.add_argument("algorithm", choices=ALGORITHM_NAMES)
    train.add_argument(
        "--sharing",
        choices=SHARING,
        help="one planner network, one network shared by the zones, or one per zone (default: "
        "the algorithm's best-ALGORITHM configuration where one is shipped, else centralised)",
    )
    add_scenario_option(train)
    train.add_argument("--actions", choices=ACTION_KINDS, help="default nearest")
    train.add_argument("--k", type=positive_int, help="zones per nearest action (default 4)")
    train.add_argument(
        "--reward", choices=REWARDS, help="what the learner learns from (default cost_per_vehicle)"
    )
    train.add_argument("--weeks", type=weeks_arg, help="training weeks (default 100)")
    train.add_argument("--seed", type=seed_arg, help="default 0")
    train.add_argument("--device", help="cpu (default) or cuda")
    # PPO learns every decision, on a fully connected or a graph network (docs/learners.md)
    train.add_argument("--decision", choices=DECISIONS, help="what a zone's action is")
    train.add_argument("--network", choices=NETWORKS, help="PPO's network (default mlp)")
    # a "week" of training is one episode: --episode-steps steps where given
    add_step_options(train)
    add_settings_options(train)
    train.add_argument("--out", required=True, help="run directory")
    train.add_argument("--quiet", action="store_true", help="no per-week progress lines")
    train.add_argument(
        "--no-tensorboard",
        dest="tensorboard",
        action="store_false",
        help="write no TensorBoard event files (default: OUT/tb/, docs/watching.md)",
    )


def run(args: argparse.Namespace) -> int:
    """Run ``savmarl train``."""
    import numpy as np
    import torch  # only when training: listing the commands needs no torch

    from savmarl.policies.settings import LEARNING_ENV

    scenario = load_scenario(args.scenario)
    config, env = resolve_run(args, LEARNING_ENV, scenario)
    # seed every library at the entry point; one thread is faster for this small network
    torch.set_num_threads(1)
    torch.manual_seed(config.seed)
    np.random.seed(config.seed)
    out = Path(args.out)
    make_folder(out)
    # one training per folder: a second one on it stops at once rather than interleave weeks
    with locked_folder(out, wait=False, what="train"):
        remove_stale_temporaries(out)
        return _train(args, scenario, config, env, out)


def resolve_run(
    args: argparse.Namespace, base_env: EnvConfig, scenario=None
) -> tuple[LearnerConfig, EnvConfig]:
    """The learner config and env of a ``train`` command line.

    Precedence, lowest first: the learning defaults (``base_env``, and `LEARNING_LEARNER`'s
    checkpoint choice on validation weeks), ``--protocol``'s preset for ``scenario``, the
    ``--config`` file (none given: the algorithm's shipped ``best-ALGORITHM`` configuration,
    where there is one), the named options (``--weeks``, ``--reward``, ``--step-minutes``,
    ...), then each ``--set`` in order.
    """
    from savmarl.policies.settings import (
        LEARNING_LEARNER,
        Settings,
        best_config,
        protocol_env,
        read_settings,
    )

    config_file = args.config if args.config is not None else best_config(args.algorithm)
    from_file = LEARNING_LEARNER.merged(read_settings(config_file))
    named_learner = {
        name: getattr(args, name)
        for name in ("sharing", "weeks", "seed", "device", "network")
        if getattr(args, name) is not None
    }
    named_env = {
        name: getattr(args, name)
        for name in ("actions", "k", "reward", "decision")
        if getattr(args, name) is not None
    }
    named_env.update(step_values(args))
    named = Settings(tuple(named_learner.items()), tuple(named_env.items()))
    given = read_settings(None, args.set or ())
    # a file may serve several algorithms (--config study); a --set is meant for this one
    check_own_fields(args.algorithm, dict(given.learner_values()))
    settings = from_file.merged(named).merged(given)
    settings = Settings(*only_choices(args.algorithm, settings)).merged(settings)
    if settings.learner_values().get("algorithm", args.algorithm) != args.algorithm:
        raise ConfigError(
            "learner.algorithm", settings.learner_values()["algorithm"],
            f"{args.algorithm!r}, the command's algorithm (or leave it out)",
        )  # fmt: skip
    config = settings.learner_config(algorithm=args.algorithm)
    protocol = getattr(args, "protocol", None)
    return config, protocol_env(protocol, scenario, base_env, settings.env_values())


def only_choices(algorithm: str, given) -> tuple[tuple, tuple]:
    """(learner, env) settings of the network and the decision an algorithm learns with where
    its registry entry allows one only and ``given`` (a `Settings`) names none: ``savmarl
    train sac`` learns the ``rebalance`` decision on the ``graph`` network unasked."""
    entry = ALGORITHMS[algorithm]
    learner = [] if "network" in given.learner_values() or len(entry.networks) > 1 else [
        ("network", entry.networks[0])]  # fmt: skip
    env = [] if "decision" in given.env_values() or len(entry.decisions) > 1 else [
        ("decision", entry.decisions[0])]  # fmt: skip
    return tuple(learner), tuple(env)


def _train(args: argparse.Namespace, scenario, config, env: EnvConfig, out: Path) -> int:
    from savmarl.policies.records import has_fares, write_evaluations_csv, write_weeks_csv
    from savmarl.policies.training import check_resumable, train

    started = time.perf_counter()
    checkpoint = out / "checkpoint.pt"
    fares = has_fares(scenario)  # revenue and profit columns only for a city with fares
    # a resumed run's weeks.csv keeps the weeks done before the interruption; config.json is
    # written only once the checkpoint is known to belong to this run
    records = check_resumable(checkpoint, scenario, config, env)
    run = {
        "scenario": scenario.name, "actions": env.actions, "k": env.k, "reward": env.reward,
        "decision": env.decision,
    }  # fmt: skip
    write_json_atomic(
        out / "config.json",
        {
            **run,
            "scenario_sha256": scenario.content_digest(),
            "learner": config.as_dict(),
            "env": env.as_dict(),
        },
    )
    resumed = len(records)

    def on_week(record) -> None:
        records.append(record)
        write_weeks_csv(out / "weeks.csv", records, fares=fares)
        if args.quiet:
            return
        per_week = (time.perf_counter() - started) / (len(records) - resumed)
        eta = per_week * (config.weeks - record.week - 1)
        # dollars first: the study's reward does not track them
        print(
            f"week {record.week + 1:>4}/{config.weeks}  cost ${record.total_cost:12,.0f}  "
            f"study reward {record.paper_reward:9.2f}  mean wait {record.mean_wait_min:6.1f} "
            f"min  loss {record.loss:8.4f}  eta {eta:6.0f} s",
            file=sys.stderr,
        )

    log = open_log(out / "tb", scenario, config, env) if args.tensorboard else None
    try:
        result = train(
            scenario, config, env=env, checkpoint=checkpoint, on_week=on_week, log=log,
            progress=out / PROGRESS,
        )  # fmt: skip
    except BaseException:
        if log is not None:  # the weeks logged stay readable; a rerun appends after them
            log.close()
        raise
    write_weeks_csv(out / "weeks.csv", result.weeks, fares=fares)
    write_evaluations_csv(out / "evaluation.csv", result.evaluations, fares=fares)
    if result.validations:
        write_evaluations_csv(out / "validation.csv", result.validations, fares=fares)
    reported = result.reported_evaluation()
    if log is not None:
        log.close(sum(r.total_cost for r in reported) / len(reported) if reported else None)
    # a "week" is one episode: a week of steps, or episode_steps of them
    per = "a week" if env.episode_steps is None else f"an episode of {env.episode_steps} steps"
    if reported:  # the headline is the greedy evaluation, dollars first
        cost = sum(r.total_cost for r in reported) / len(reported)
        paper = sum(r.paper_reward for r in reported) / len(reported)
        profit = sum(r.profit for r in reported) / len(reported)
        chosen = (
            "" if result.selected_week is None
            else f" of the network after week {result.selected_week}, chosen on "
            f"{config.validation_weeks} validation weeks"
        )  # fmt: skip
        earned = f", profit ${profit:,.0f}" if fares else ""  # revenue less costs, with fares
        headline = (
            f"greedy evaluation{chosen} on {len(reported)} weeks: cost ${cost:,.0f} {per}"
            f"{earned}, study reward {paper:.2f}"
        )
    else:
        last = result.weeks[-1]
        headline = (
            f"no evaluation (eval_weeks=0); last training week: cost ${last.total_cost:,.0f}, "
            f"study reward {last.paper_reward:.2f}"
        )
    print(
        f"trained {args.algorithm} ({config.sharing}) for {len(result.weeks)} weeks in "
        f"{time.perf_counter() - started:.1f} s; {headline}; checkpoint {checkpoint}"
    )
    return 0


def open_log(folder: Path, scenario, config: LearnerConfig, env: EnvConfig):
    """The run's `TrainingLog` in ``folder``, with the resolved config as its hparams."""
    from savmarl.policies.eventlog import TrainingLog

    hparams = {"scenario": scenario.name, "learner": config.as_dict(), "env": env.as_dict()}
    return TrainingLog(folder, hparams)
