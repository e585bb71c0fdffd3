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
from savmarl.scenario import HOURS_PER_WEEK, Scenario
from savmarl.sim import Simulator


@dataclass(frozen=True)
class PolicyTiming:
    """One policy's measured week."""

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
    """One hour of the bare simulator under fixed decisions."""
    env_ms_per_step: float
    """One hour of the zones-as-agents parallel env, observations and infos included."""
    env_overhead_ms: float
    """env_ms_per_step - core_ms_per_step: what the env adds over the core."""
    rebalance_env_ms_per_step: float
    """One hour of the planner env under ``decision="rebalance"``, its min-cost flow included."""
    rebalance_overhead_ms: float
    """rebalance_env_ms_per_step - core_ms_per_step."""
    machine: str


def _peak_rss_mb() -> float:
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return peak / 2**20 if sys.platform == "darwin" else peak / 1024  # bytes on macOS, else KiB


def run_bench(scenario: Scenario, *, weeks: int = 1, seed: int = 0) -> BenchResult:
    """Simulate ``weeks`` weeks under the stay and the random policy, after a warm-up hour.

    The policies decide from the planner's observation and mask each hour, computed from the
    simulator directly; what the env adds on top is measured separately.
    """
    table = action_table(scenario, "nearest", 4)
    context = PolicyContext(scenario, table)
    warm_up = Simulator(scenario)
    warm_up.reset(seed)
    started = time.perf_counter()
    warm_up.step(np.arange(scenario.n_zones))
    first_call = time.perf_counter() - started
    timings = []
    for name in ("stay", "random"):
        policy = make_policy(name, context)
        started = time.perf_counter()
        requests = _simulate(scenario, policy, table, weeks, seed)
        elapsed = time.perf_counter() - started
        timings.append(PolicyTiming(name, elapsed / weeks, requests / elapsed, requests))
    core_ms, env_ms, rebalance_ms = _env_overhead(scenario, seed)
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
    )


def _simulate(scenario: Scenario, policy, table: np.ndarray, weeks: int, seed: int) -> int:
    """The core loop: the policy's decisions from the planner's view, then one simulated hour."""
    sim = Simulator(scenario)
    sim.reset(seed)
    policy.reset(seed)
    requests = 0
    for _ in range(weeks * HOURS_PER_WEEK):
        mask = action_mask(sim, table)
        actions = policy.act(planner_observation(sim), mask, {})
        requests += sim.step(to_destinations(table, actions, mask)[0]).requests
    return requests


def _env_overhead(scenario: Scenario, seed: int) -> tuple[float, float, float]:
    """Milliseconds per hourly step of the core, of the parallel env under the same decisions,
    and of the planner env rebalancing towards random shares every hour."""
    from savmarl import fleet_v0

    hours = HOURS_PER_WEEK
    sim = Simulator(scenario)
    sim.reset(seed)
    stay = np.arange(scenario.n_zones)
    started = time.perf_counter()
    for _ in range(hours):
        sim.step(stay)
    core_ms = 1000 * (time.perf_counter() - started) / hours
    env = fleet_v0.parallel_env(scenario=scenario, actions="all", episode_hours=hours)
    env.reset(seed=seed)
    actions = {agent: i for i, agent in enumerate(env.possible_agents)}  # "all": stay = own index
    started = time.perf_counter()
    for _ in range(hours):
        env.step(actions)
    env_ms = 1000 * (time.perf_counter() - started) / hours
    planner = fleet_v0.parallel_env(
        scenario=scenario, centralised=True, decision="rebalance", episode_hours=hours
    )
    planner.reset(seed=seed)
    shares = np.random.default_rng(seed).random((hours, scenario.n_zones)).astype(np.float32)
    started = time.perf_counter()
    for hour in range(hours):
        planner.step({"planner": shares[hour]})
    rebalance_ms = 1000 * (time.perf_counter() - started) / hours
    return core_ms, env_ms, rebalance_ms


def format_bench(result: BenchResult) -> str:
    """A short human-readable report."""
    lines = [
        f"savmarl bench: {result.scenario}, {result.weeks} simulated week(s) per policy "
        f"({HOURS_PER_WEEK * result.weeks} hourly steps)",
    ]
    for t in result.policies:
        lines.append(
            f"  {t.policy:<7} {t.trips_per_s:>12,.0f} trips/s  {t.seconds_per_week:7.3f} s/week  "
            f"({t.requests:,} requests)"
        )
    lines.append(
        f"  env step {result.env_ms_per_step:.3f} ms, core step {result.core_ms_per_step:.3f} ms: "
        f"the parallel env adds {result.env_overhead_ms:.3f} ms per hourly step"
    )
    lines.append(
        f"  rebalance planner step {result.rebalance_env_ms_per_step:.3f} ms: the flow and the "
        f"env add {result.rebalance_overhead_ms:.3f} ms per hourly step"
    )
    lines.append(f"  peak memory {result.peak_mb:.0f} MB (process RSS)")
    lines.append(f"  first simulated hour (kernel load or compile) {result.first_call_s:.2f} s")
    return "\n".join(lines)


def bench_dict(result: BenchResult) -> dict:
    """JSON-ready figures, with the keys trips_per_s, seconds_per_week and peak_mb."""
    return asdict(result)
