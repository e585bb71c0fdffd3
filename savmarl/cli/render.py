"""``savmarl render``: play a policy on a scenario for some hours and write a GIF of it."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from savmarl.cli.args import add_scenario_option, positive_int, seed_arg
from savmarl.errors import ConfigError
from savmarl.policies import PolicyContext, list_policies, make_policy
from savmarl.scenario import load_scenario
from savmarl.vocabulary import ACTION_KINDS

MAX_HOURS = 24 * 7 * 4
"""The longest film: four weeks of frames."""


def add_parser(commands: argparse._SubParsersAction) -> None:
    """Add ``render`` to the ``savmarl`` command."""
    render = commands.add_parser(
        "render",
        help="play a policy on a scenario and write a GIF of its hours",
        description="Play a policy (a baseline, or trained weights with --checkpoint) on a "
        "scenario hour by hour and write one GIF frame an hour: the vehicles by state, the "
        "waiting clients, the hour's moves as arrows between zone centroids (width by count) "
        "and the KPIs so far.",
    )
    add_scenario_option(render)
    render.add_argument("--policy", default="mpc", choices=list_policies())
    render.add_argument("--checkpoint", default=None, help="trained weights (a learned policy)")
    render.add_argument("--hours", type=positive_int, default=24, help="hours to play (24)")
    render.add_argument("--seed", type=seed_arg, default=0)
    render.add_argument("--actions", default="nearest", choices=ACTION_KINDS)
    render.add_argument("--k", type=positive_int, default=4, help="zones per nearest action")
    render.add_argument("--fps", type=positive_int, default=4, help="frames a second (4)")
    render.add_argument("--size", type=positive_int, default=640, help="frame width, pixels")
    render.add_argument("--out", required=True, help="the GIF to write (FILE.gif)")


def run(args: argparse.Namespace) -> int:
    """Run ``savmarl render``."""
    if args.hours > MAX_HOURS:
        raise ConfigError("--hours", args.hours, f"at most {MAX_HOURS} (four weeks)")
    if Path(args.out).suffix.lower() != ".gif":
        raise ConfigError("--out", args.out, "a file name ending in .gif")
    if not 120 <= args.size <= 2000:
        raise ConfigError("--size", args.size, "120..2000 pixels")
    # the envs load numba's kernels and matplotlib: only when a film is made
    import numpy as np

    from savmarl.envs.core import EnvConfig
    from savmarl.envs.parallel import FleetPlannerParallelEnv
    from savmarl.envs.planner import action_table
    from savmarl.envs.render import Renderer, moves_of, save_gif
    from savmarl.envs.rollout import policy_env_config, run_seeds

    started = time.perf_counter()
    scenario = load_scenario(args.scenario)
    env_config = EnvConfig(actions=args.actions, k=args.k)
    table = action_table(scenario, env_config.actions, env_config.k)
    policy = make_policy(args.policy, PolicyContext(scenario, table, args.checkpoint))
    config = policy_env_config(policy, env_config, args.hours)
    env = FleetPlannerParallelEnv(scenario, config)
    env_seed, policy_seed = run_seeds(args.seed)
    observations, infos = env.reset(seed=env_seed)
    policy.reset(policy_seed)
    if getattr(policy, "needs_what_if", False):
        policy.what_if = env.core.what_if
    renderer = Renderer(scenario, "rgb_array", size_px=args.size)
    frames = []
    totals = {"served": 0, "abandoned": 0, "relocations": 0, "cost": 0.0, "wait": 0.0}
    try:
        while env.agents:
            info = infos["planner"]
            action = policy.act(observations["planner"], np.stack(info[env.core.mask_key]), info)
            observations, _, _, _, infos = env.step({"planner": action})
            hour = env.core.last_metrics
            totals["served"] += hour.served
            totals["abandoned"] += hour.abandoned
            totals["relocations"] += hour.relocations
            totals["cost"] += hour.wait_cost + hour.empty_cost + hour.parking_cost
            totals["wait"] += hour.mean_wait_min * hour.served
            mean_wait = totals["wait"] / totals["served"] if totals["served"] else 0.0
            caption = (
                f"{args.policy}  hour {hour.hour + 1}/{args.hours}  served {totals['served']:,}"
                f"  abandoned {totals['abandoned']:,}  mean wait {mean_wait:.1f} min  "
                f"relocations {totals['relocations']:,}  cost ${totals['cost']:,.0f}"
            )
            moves = moves_of(env.core.last_plan, scenario.n_zones)
            frames.append(renderer.draw(env.core.sim, hour, moves, caption))
    finally:
        renderer.close()
    path = save_gif(frames, args.out, fps=args.fps)
    print(
        f"rendered {len(frames)} hours of {scenario.name} under {args.policy} in "
        f"{time.perf_counter() - started:.1f} s: {path}",
        file=sys.stderr,
    )
    return 0
