"""``savmarl simulate``: run a policy on a scenario and print the run's KPIs."""

from __future__ import annotations

import argparse
import dataclasses
import json

from savmarl.cli.args import (
    add_scenario_option,
    add_step_options,
    env_step,
    positive_int,
    run_env,
    seed_arg,
    weeks_arg,
)
from savmarl.policies import PolicyContext, list_policies, make_policy
from savmarl.scenario import load_scenario
from savmarl.vocabulary import ACTION_KINDS

WEEKLY_REWARD_HELP = "sum of the study's hourly rewards over each week"


def add_parser(commands: argparse._SubParsersAction) -> None:
    """Add ``simulate`` to the ``savmarl`` command."""
    simulate = commands.add_parser(
        "simulate",
        help="run a policy on a scenario and print its KPIs",
        description="Run a policy on a scenario for some weeks and print the run's KPIs.",
    )
    add_scenario_option(simulate)
    simulate.add_argument("--policy", default="stay", choices=list_policies())
    simulate.add_argument("--weeks", type=weeks_arg, default=1, help="weeks to simulate")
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
    from savmarl.policies.records import FARE_KPIS, has_fares

    scenario = load_scenario(args.scenario)
    env = run_env(args, scenario, EnvConfig(actions=args.actions, k=args.k))
    table = action_table(scenario, env.actions, env.k)
    context = PolicyContext(scenario, table, args.checkpoint, step_minutes=env_step(env))
    policy = make_policy(args.policy, context)
    result = run_policy(scenario, policy, weeks=args.weeks, seed=args.seed, config=env)
    summary = dataclasses.asdict(result.summary)
    fares = has_fares(scenario)
    if not fares:  # a city without fares reports no revenue or profit: its report as ever
        for name in FARE_KPIS:
            summary.pop(name, None)
    report = {
        "scenario": scenario.name,
        "policy": args.policy,
        "actions": args.actions,
        "k": args.k if args.actions == "nearest" else None,
        "weeks": args.weeks,
        "seed": args.seed,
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
    print(
        f"savmarl simulate: {scenario.name}, policy {args.policy}, {args.weeks} week(s), "
        f"seed {args.seed}"
    )
    from savmarl.sim.metrics import shown_rows

    # every KPI declared with a row (savmarl.sim.metrics.Kpi.shown), then the weekly rewards
    rows = [*shown_rows(result.summary)]
    if fares:  # revenue and profit beside the cost
        rows += [
            ("revenue", f"${report['revenue']:,.0f}"),
            ("vehicle-time cost", f"${report['vehicle_time_cost']:,.0f}"),
            ("profit", f"${report['profit']:,.0f}"),
        ]
    rows.append(("weekly reward", ", ".join(f"{r:.1f}" for r in report["weekly_reward"])))
    width = max(len(label) for label, _ in rows)
    for label, value in rows:
        print(f"  {label:<{width}}  {value}")
    print(f"  (weekly reward: {WEEKLY_REWARD_HELP})")
    return 0
