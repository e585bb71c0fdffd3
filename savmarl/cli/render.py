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
        "waiting clients, the hour's relocations as arrows between zone centroids (width by "
        "count) and the KPIs so far; --map draws the flow map of the hours played.",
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
    render.add_argument("--out", default=None, help="the GIF to write (FILE.gif)")
    render.add_argument(
        "--map",
        default=None,
        help="also (or only) write the flow map of the hours played (FILE.png): relocations "
        "between zones and waiting clients, by time-of-day band",
    )


def run(args: argparse.Namespace) -> int:
    """Run ``savmarl render``."""
    if args.hours > MAX_HOURS:
        raise ConfigError("--hours", args.hours, f"at most {MAX_HOURS} (four weeks)")
    if args.out is None and args.map is None:
        raise ConfigError("--out", None, "a GIF to write (FILE.gif), or a flow map (--map)")
    if args.out is not None and Path(args.out).suffix.lower() != ".gif":
        raise ConfigError("--out", args.out, "a file name ending in .gif")
    if args.map is not None and Path(args.map).suffix.lower() != ".png":
        raise ConfigError("--map", args.map, "a file name ending in .png")
    if not 120 <= args.size <= 2000:
        raise ConfigError("--size", args.size, "120..2000 pixels")
    # the envs load numba's kernels and matplotlib: only when a film is made
    from savmarl.envs.core import EnvConfig, FleetCore
    from savmarl.envs.parallel import FleetPlannerParallelEnv
    from savmarl.envs.render import Renderer, save_gif
    from savmarl.envs.rollout import play_episode, policy_env_config, run_seeds
    from savmarl.experiments.flowmaps import FlowTally, plot_flow_maps

    started = time.perf_counter()
    scenario = load_scenario(args.scenario)
    env_config = EnvConfig(actions=args.actions, k=args.k)
    policy = make_policy(args.policy, PolicyContext.of_env(scenario, env_config, args.checkpoint))
    env = FleetPlannerParallelEnv(scenario, policy_env_config(policy, env_config, args.hours))
    renderer = Renderer(scenario, "rgb_array", size_px=args.size) if args.out else None
    tally = FlowTally(scenario.n_zones)
    frames = []
    totals = {"served": 0, "abandoned": 0, "relocations": 0, "cost": 0.0, "wait": 0.0}

    def draw(core: FleetCore) -> None:
        hour = core.last_metrics
        tally.observe(core.sim, hour.hour_of_week)
        if renderer is None:
            return
        totals["served"] += hour.served
        totals["abandoned"] += hour.abandoned
        totals["relocations"] += hour.relocations
        totals["cost"] += hour.total_cost
        totals["wait"] += hour.mean_wait_min * hour.served
        mean_wait = totals["wait"] / totals["served"] if totals["served"] else 0.0
        caption = (
            f"{args.policy}  hour {hour.hour + 1}/{args.hours}  served {totals['served']:,}"
            f"  abandoned {totals['abandoned']:,}  mean wait {mean_wait:.1f} min  "
            f"relocations {totals['relocations']:,}  cost ${totals['cost']:,.0f}"
        )
        # the relocation legs the step started, by pair: its moves and its routed drop-offs
        frames.append(renderer.draw(core.sim, hour, core.sim.last_relocations, caption))

    try:
        play_episode(env, policy, *run_seeds(args.seed), on_step=draw)
    finally:
        if renderer is not None:
            renderer.close()
    written = []
    if args.out is not None:
        written.append(str(save_gif(frames, args.out, fps=args.fps)))
    if args.map is not None:
        title = f"{scenario.name}, {args.hours} hours from seed {args.seed}"
        written.append(str(plot_flow_maps(scenario, [(args.policy, tally)], args.map, title=title)))
    print(
        f"rendered {args.hours} hours of {scenario.name} under {args.policy} in "
        f"{time.perf_counter() - started:.1f} s: {', '.join(written)}",
        file=sys.stderr,
    )
    return 0
