"""``savmarl train``: train a learner week by week, resumably."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

from savmarl.cli.args import add_scenario_option, positive_int, seed_arg, weeks_arg
from savmarl.envs.core import EnvConfig
from savmarl.io import (
    locked_folder,
    make_folder,
    remove_stale_temporaries,
    write_json_atomic,
)
from savmarl.policies.config import LearnerConfig
from savmarl.scenario import load_scenario
from savmarl.vocabulary import ACTION_KINDS, ALGORITHMS, DECISIONS, NETWORKS, REWARDS, SHARING


def add_parser(commands: argparse._SubParsersAction) -> None:
    """Add ``train`` to the ``savmarl`` command."""
    train = commands.add_parser(
        "train",
        help="train DQN, Double DQN, REINFORCE, PPO or VDN",
        description="Train a learner week by week. Outputs go to --out: checkpoint.pt (resumed "
        "when the same command runs again), weeks.csv and config.json.",
    )
    train.add_argument("algorithm", choices=ALGORITHMS)
    train.add_argument(
        "--sharing",
        default="centralised",
        choices=SHARING,
        help="one planner network, one network shared by the zones, or one per zone",
    )
    add_scenario_option(train)
    train.add_argument("--actions", default="nearest", choices=ACTION_KINDS)
    train.add_argument("--k", type=positive_int, default=4, help="zones per nearest action")
    train.add_argument("--reward", default="paper", choices=REWARDS)
    # PPO learns every decision, on a fully connected or a graph network (docs/learners.md)
    train.add_argument(
        "--decision", default="destination", choices=DECISIONS, help="what a zone's action is"
    )
    train.add_argument("--network", default="mlp", choices=NETWORKS, help="PPO's network")
    train.add_argument("--weeks", type=weeks_arg, default=100, help="training weeks")
    train.add_argument("--seed", type=seed_arg, default=0)
    train.add_argument("--device", default="cpu", help="cpu (default) or cuda")
    train.add_argument("--out", required=True, help="run directory")
    train.add_argument("--quiet", action="store_true", help="no per-week progress lines")


def run(args: argparse.Namespace) -> int:
    """Run ``savmarl train``."""
    import torch  # only when training: listing the commands needs no torch

    # seed every library at the entry point; one thread is faster for this small network
    torch.set_num_threads(1)
    torch.manual_seed(args.seed)
    np.random.seed(args.seed)
    config = LearnerConfig(
        algorithm=args.algorithm, sharing=args.sharing, weeks=args.weeks, seed=args.seed,
        device=args.device, network=args.network,
    )  # fmt: skip
    scenario = load_scenario(args.scenario)
    env = EnvConfig(actions=args.actions, k=args.k, reward=args.reward, decision=args.decision)
    out = Path(args.out)
    make_folder(out)
    # one training per folder: a second one on it stops at once rather than interleave weeks
    with locked_folder(out, wait=False, what="train"):
        remove_stale_temporaries(out)
        return _train(args, scenario, config, env, out)


def _train(args: argparse.Namespace, scenario, config, env: EnvConfig, out: Path) -> int:
    from savmarl.policies.training import check_resumable, train, write_weeks_csv

    started = time.perf_counter()
    checkpoint = out / "checkpoint.pt"
    # a resumed run's weeks.csv keeps the weeks done before the interruption; config.json is
    # written only once the checkpoint is known to belong to this run
    records = check_resumable(checkpoint, scenario, config, env)
    run = {
        "scenario": scenario.name, "actions": args.actions, "k": args.k, "reward": args.reward,
        "decision": args.decision,
    }  # fmt: skip
    write_json_atomic(
        out / "config.json",
        {**run, "scenario_sha256": scenario.content_digest(), "learner": config.as_dict()},
    )
    resumed = len(records)

    def on_week(record) -> None:
        records.append(record)
        write_weeks_csv(out / "weeks.csv", records)
        if args.quiet:
            return
        per_week = (time.perf_counter() - started) / (len(records) - resumed)
        eta = per_week * (config.weeks - record.week - 1)
        print(
            f"week {record.week + 1:>4}/{config.weeks}  reward {record.reward:9.2f}  "
            f"mean wait {record.mean_wait_min:6.1f} min  loss {record.loss:8.4f}  "
            f"eta {eta:6.0f} s",
            file=sys.stderr,
        )

    result = train(scenario, config, env=env, checkpoint=checkpoint, on_week=on_week)
    write_weeks_csv(out / "weeks.csv", result.weeks)
    last = result.weeks[-1]
    print(
        f"trained {args.algorithm} ({args.sharing}) for {len(result.weeks)} weeks in "
        f"{time.perf_counter() - started:.1f} s; last week's reward {last.reward:.2f}; "
        f"checkpoint {out / 'checkpoint.pt'}"
    )
    return 0
