"""`savmarl bench`: simulation speed and memory on a built-in scenario."""

from __future__ import annotations

import platform
import resource
import sys
import time
from dataclasses import asdict, dataclass

import numpy as np

from savmarl.envs.planner import action_mask, action_table, planner_observation, to_destinations
from savmarl.policies import PolicyContext, make_policy
from savmarl.policies.base import steps_in_hours
from savmarl.scenario import HOURS_PER_WEEK, Scenario
from savmarl.sim import Simulator


@dataclass(frozen=True)
class PolicyTiming:
    """One policy's measured week (of the bench's steps)."""

    policy: str
    seconds_per_week: float
    trips_per_s: float
    requests: int


@dataclass(frozen=True)
class BenchResult:
    """Headline figures are the slower policy's; ``peak_mb`` is the process's peak RSS."""

    scenario: str
    weeks: int
    trips_per_s: float
    seconds_per_week: float
    peak_mb: float
    first_call_s: float
    """Time of the first simulated hour: loading the compiled kernel, or compiling it."""
    policies: list[PolicyTiming]
    core_ms_per_step: float
    """One step of the bare simulator under fixed decisions."""
    env_ms_per_step: float
    """One step of the zones-as-agents parallel env, observations and infos included."""
    env_overhead_ms: float
    """env_ms_per_step - core_ms_per_step: what the env adds over the core."""
    rebalance_env_ms_per_step: float
    """One step of the planner env under ``decision="rebalance"``, its min-cost flow included."""
    rebalance_overhead_ms: float
    """rebalance_env_ms_per_step - core_ms_per_step."""
    machine: str
    step_minutes: int = 60
    """Minutes per simulated step."""
    episode_steps: int | None = None
    """With a short episode measured: its steps (None: none measured)."""
    episode_ms: float | None = None
    """The median time of one episode of ``episode_steps`` steps under ``stay``, reset
    included, through the same loop as the weeks."""
    env_episode_ms: float | None = None
    """The same episode in the planner env under ``decision="rebalance"`` (shares that keep
    the idle fleet where it is: stay through the min-cost flow), reset included."""


def _peak_rss_mb() -> float:
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return peak / 2**20 if sys.platform == "darwin" else peak / 1024  # bytes on macOS, else KiB


EPISODE_REPEATS = 20
"""Short episodes timed to take their median: one lasts milliseconds."""


def run_bench(
    scenario: Scenario,
    *,
    weeks: int = 1,
    seed: int = 0,
    step_minutes: int = 60,
    episode_steps: int | None = None,
) -> BenchResult:
    """Simulate ``weeks`` weeks in steps of ``step_minutes`` under the stay and the random
    policy, after a warm-up step; with ``episode_steps``, also time episodes of that many
    steps under stay (the median of `EPISODE_REPEATS`).

    The policies decide from the planner's observation and mask each step, computed from the
    simulator directly; what the env adds on top is measured separately.
    """
    table = action_table(scenario, "nearest", 4)
    context = PolicyContext(scenario, table, step_minutes=step_minutes)
    warm_up = Simulator(scenario, step_minutes=step_minutes)
    warm_up.reset(seed)
    started = time.perf_counter()
    warm_up.step(np.arange(scenario.n_zones))
    first_call = time.perf_counter() - started
    timings = []
    for name in ("stay", "random"):
        policy = make_policy(name, context)
        started = time.perf_counter()
        steps = weeks * steps_in_hours(HOURS_PER_WEEK, step_minutes)
        requests = _simulate(scenario, policy, table, steps, seed, step_minutes)
        elapsed = time.perf_counter() - started
        timings.append(PolicyTiming(name, elapsed / weeks, requests / elapsed, requests))
    core_ms, env_ms, rebalance_ms = _env_overhead(scenario, seed, step_minutes)
    episode = env_episode = None
    if episode_steps is not None:
        episode, env_episode = _episodes(scenario, table, seed, step_minutes, episode_steps)
    slowest = max(timings, key=lambda t: t.seconds_per_week)
    return BenchResult(
        scenario=scenario.name,
        weeks=weeks,
        trips_per_s=min(t.trips_per_s for t in timings),
        seconds_per_week=slowest.seconds_per_week,
        peak_mb=_peak_rss_mb(),
        first_call_s=first_call,
        policies=timings,
        core_ms_per_step=core_ms,
        env_ms_per_step=env_ms,
        env_overhead_ms=env_ms - core_ms,
        rebalance_env_ms_per_step=rebalance_ms,
        rebalance_overhead_ms=rebalance_ms - core_ms,
        machine=f"{platform.machine()}, Python {platform.python_version()}",
        step_minutes=step_minutes,
        episode_steps=episode_steps,
        episode_ms=episode,
        env_episode_ms=env_episode,
    )


def _simulate(
    scenario: Scenario, policy, table: np.ndarray, steps: int, seed: int, step_minutes: int = 60
) -> int:
    """The core loop: the policy's decisions from the planner's view, then one simulated step."""
    sim = Simulator(scenario, step_minutes=step_minutes)
    sim.reset(seed)
    policy.reset(seed)
    requests = 0
    for _ in range(steps):
        mask = action_mask(sim, table)
        actions = policy.act(planner_observation(sim), mask, {})
        requests += sim.step(to_destinations(table, actions, mask)[0]).requests
    return requests


def _episodes(
    scenario: Scenario, table: np.ndarray, seed: int, step_minutes: int, steps: int
) -> tuple[float, float]:
    """Median milliseconds of an episode of ``steps`` steps under stay: in the core loop, and
    in the planner env rebalancing to the idle fleet's own shares (reset included in both)."""
    from savmarl import fleet_v0
    from savmarl.envs.core import ZONE_PREFIX

    stay = make_policy("stay", PolicyContext(scenario, table, step_minutes=step_minutes))
    _simulate(scenario, stay, table, steps, seed, step_minutes)  # warm: the first is slower
    core = []
    for repeat in range(EPISODE_REPEATS):
        started = time.perf_counter()
        _simulate(scenario, stay, table, steps, seed + repeat, step_minutes)
        core.append(time.perf_counter() - started)
    planner = fleet_v0.parallel_env(
        scenario=scenario, centralised=True, decision="rebalance", mask_mode="info",
        step_minutes=step_minutes, episode_steps=steps,
    )  # fmt: skip
    env = []
    for repeat in range(EPISODE_REPEATS + 1):
        started = time.perf_counter()
        _, infos = planner.reset(seed=seed + repeat)
        while planner.agents:
            parked = np.asarray(infos["planner"][ZONE_PREFIX + "parked"], np.float64)
            shares = parked / parked.sum() if parked.sum() else parked
            _, _, _, _, infos = planner.step({"planner": shares.astype(np.float32)})
        env.append(time.perf_counter() - started)
    return 1000 * float(np.median(core)), 1000 * float(np.median(env[1:]))


def _env_overhead(
    scenario: Scenario, seed: int, step_minutes: int = 60
) -> tuple[float, float, float]:
    """Milliseconds per step of the core, of the parallel env under the same decisions, and
    of the planner env rebalancing towards random shares every step (a week of hourly steps,
    as many steps at other lengths)."""
    from savmarl import fleet_v0

    hours = HOURS_PER_WEEK
    sim = Simulator(scenario, step_minutes=step_minutes)
    sim.reset(seed)
    stay = np.arange(scenario.n_zones)
    started = time.perf_counter()
    for _ in range(hours):
        sim.step(stay)
    core_ms = 1000 * (time.perf_counter() - started) / hours
    length = {"episode_hours": hours} if step_minutes == 60 else {"episode_steps": hours}
    env = fleet_v0.parallel_env(
        scenario=scenario, actions="all", step_minutes=step_minutes, **length
    )
    env.reset(seed=seed)
    actions = {agent: i for i, agent in enumerate(env.possible_agents)}  # "all": stay = own index
    started = time.perf_counter()
    for _ in range(hours):
        env.step(actions)
    env_ms = 1000 * (time.perf_counter() - started) / hours
    planner = fleet_v0.parallel_env(
        scenario=scenario, centralised=True, decision="rebalance", step_minutes=step_minutes,
        **length,
    )  # fmt: skip
    planner.reset(seed=seed)
    shares = np.random.default_rng(seed).random((hours, scenario.n_zones)).astype(np.float32)
    started = time.perf_counter()
    for hour in range(hours):
        planner.step({"planner": shares[hour]})
    rebalance_ms = 1000 * (time.perf_counter() - started) / hours
    return core_ms, env_ms, rebalance_ms


def format_bench(result: BenchResult) -> str:
    """A short human-readable report."""
    steps = steps_in_hours(HOURS_PER_WEEK, result.step_minutes) * result.weeks
    kind = "hourly" if result.step_minutes == 60 else f"{result.step_minutes}-minute"
    lines = [
        f"savmarl bench: {result.scenario}, {result.weeks} simulated week(s) per policy "
        f"({steps} {kind} steps)",
    ]
    for t in result.policies:
        lines.append(
            f"  {t.policy:<7} {t.trips_per_s:>12,.0f} trips/s  {t.seconds_per_week:7.3f} s/week  "
            f"({t.requests:,} requests)"
        )
    lines.append(
        f"  env step {result.env_ms_per_step:.3f} ms, core step {result.core_ms_per_step:.3f} ms: "
        f"the parallel env adds {result.env_overhead_ms:.3f} ms per {kind} step"
    )
    lines.append(
        f"  rebalance planner step {result.rebalance_env_ms_per_step:.3f} ms: the flow and the "
        f"env add {result.rebalance_overhead_ms:.3f} ms per {kind} step"
    )
    if result.episode_steps is not None:
        lines.append(
            f"  a {result.episode_steps}-step episode under stay: {result.episode_ms:.2f} ms "
            f"in the core, {result.env_episode_ms:.2f} ms in the rebalance planner env "
            f"(medians of {EPISODE_REPEATS}, reset included)"
        )
    lines.append(f"  peak memory {result.peak_mb:.0f} MB (process RSS)")
    first = "hour" if result.step_minutes == 60 else "step"
    lines.append(f"  first simulated {first} (kernel load or compile) {result.first_call_s:.2f} s")
    return "\n".join(lines)


def bench_dict(result: BenchResult) -> dict:
    """JSON-ready figures, with the keys trips_per_s, seconds_per_week and peak_mb."""
    return asdict(result)
