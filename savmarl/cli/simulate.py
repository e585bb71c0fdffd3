"""``savmarl simulate``: run a policy on a scenario and print the run's KPIs."""

from __future__ import annotations

import argparse
import dataclasses
import json

from savmarl.cli.args import (
    add_scenario_option,
    add_step_options,
    positive_int,
    run_env,
    seed_arg,
    weeks_arg,
)
from savmarl.policies import PolicyContext, list_policies, make_policy
from savmarl.scenario import load_scenario
from savmarl.vocabulary import ACTION_KINDS

WEEKLY_REWARD_HELP = "sum of the study's hourly rewards over each week"
EPISODE_REWARD_HELP = "sum of the study's per-step rewards over the episode"
SHOWN_OPTIONS = ("step_minutes", "episode_steps", "matching", "patience", "reward", "start_hour")
"""Env options the report names where the run changed them (the study's hourly week: none)."""


def add_parser(commands: argparse._SubParsersAction) -> None:
    """Add ``simulate`` to the ``savmarl`` command."""
    simulate = commands.add_parser(
        "simulate",
        help="run a policy on a scenario and print its KPIs",
        description="Run a policy on a scenario for some weeks and print the run's KPIs.",
    )
    add_scenario_option(simulate)
    simulate.add_argument("--policy", default="stay", choices=list_policies())
    simulate.add_argument(
        "--weeks",
        type=weeks_arg,
        help="weeks to simulate (default 1; with --episode-steps or a protocol's episode: "
        "one episode of its steps)",
    )
    simulate.add_argument("--seed", type=seed_arg, default=0)
    simulate.add_argument(
        "--actions",
        default="nearest",
        choices=ACTION_KINDS,
        help="action space: the k nearest zones, or all zones",
    )
    simulate.add_argument("--k", type=positive_int, default=4, help="zones per nearest action")
    simulate.add_argument(
        "--checkpoint",
        default=None,
        help="trained weights (the policies dqn, ddqn, reinforce, ppo and vdn)",
    )
    add_step_options(simulate)
    simulate.add_argument("--json", action="store_true", help="print machine-readable JSON")


def run(args: argparse.Namespace) -> int:
    """Run ``savmarl simulate``."""
    # the envs load numba's kernels: only when a run starts, so that --help stays quick
    from savmarl.envs.core import EnvConfig
    from savmarl.envs.planner import action_table
    from savmarl.envs.rollout import run_policy
    from savmarl.errors import ConfigError
    from savmarl.policies.records import FARE_KPIS, has_fares
    from savmarl.sim import summarize

    scenario = load_scenario(args.scenario)
    env = run_env(args, scenario, EnvConfig(actions=args.actions, k=args.k))
    # an episode of set steps (--episode-steps, a protocol's) is played once, whole
    episode = env.episode_steps is not None
    if episode and args.weeks is not None:
        raise ConfigError(
            "--weeks", args.weeks, f"left out: the run is one episode of {env.episode_steps} steps"
        )
    weeks = None if episode else (args.weeks or 1)
    table = action_table(scenario, env.actions, env.k)
    context = PolicyContext(scenario, table, args.checkpoint, step_minutes=env.step_minutes)
    policy = make_policy(args.policy, context)
    result = run_policy(scenario, policy, weeks=weeks, seed=args.seed, config=env)
    # the run's KPIs over its steps (per day and per hour by the step's length)
    kpis = summarize(result.hours, scenario.fleet_size, env.step_minutes)
    summary = dataclasses.asdict(kpis)
    fares = has_fares(scenario)
    if not fares:  # a city without fares reports no revenue or profit: its report as ever
        for name in FARE_KPIS:
            summary.pop(name, None)
    report = {
        "scenario": scenario.name,
        "policy": args.policy,
        "actions": args.actions,
        "k": args.k if args.actions == "nearest" else None,
        "weeks": weeks,
        "seed": args.seed,
        **{name: value for name, value in env.changed().items() if name in SHOWN_OPTIONS},
        "generated": summary.pop("requests"),
        "served": summary.pop("served"),
        "abandoned": summary.pop("abandoned"),
        "still_waiting": summary.pop("waiting_at_end"),
        "weekly_reward": result.weekly_rewards,
        "illegal_actions": result.illegal_actions,
        **summary,
    }
    if args.json:
        print(json.dumps(report, indent=2))
        return 0
    length = f"{weeks} week(s)" if weeks else f"one episode of {env.episode_steps} steps"
    if env.step_minutes != EnvConfig().step_minutes:
        length += f" of {env.step_minutes} minutes"
    print(f"savmarl simulate: {scenario.name}, policy {args.policy}, {length}, seed {args.seed}")
    from savmarl.sim.metrics import shown_rows

    # every KPI declared with a row (savmarl.sim.metrics.Kpi.shown), then the weekly rewards
    rows = [*shown_rows(kpis)]
    if fares:  # revenue and profit beside the cost
        rows += [
            ("revenue", f"${report['revenue']:,.0f}"),
            ("vehicle-time cost", f"${report['vehicle_time_cost']:,.0f}"),
            ("profit", f"${report['profit']:,.0f}"),
        ]
    reward = "weekly reward" if weeks else "episode reward"
    rows.append((reward, ", ".join(f"{r:.1f}" for r in report["weekly_reward"])))
    width = max(len(label) for label, _ in rows)
    for label, value in rows:
        print(f"  {label:<{width}}  {value}")
    print(f"  ({reward}: {WEEKLY_REWARD_HELP if weeks else EPISODE_REWARD_HELP})")
    return 0
