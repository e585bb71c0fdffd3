"""A learner's training speed against the simulator's own, measured in one process.

    python -m savmarl.experiments.train_bench ppo --weeks 100 [--decision rebalance --network graph]

It runs `savmarl bench`'s one-week measurement (`run_bench`) and then one training run on the
same scenario, and prints as JSON: the bench's seconds per simulated week, the training's wall
and CPU seconds with the greedy evaluations taken out (the target excludes them), their ratio
to the bench's time for as many weeks (the speed target of docs/performance.md), and where the
training's time went: the env's steps (simulation, observations, masks, the rebalancing flow),
the learner's acting and its updates. The evaluations' own time is printed apart.
"""

from __future__ import annotations

import argparse
import json
import time
from collections.abc import Callable
from typing import Any

from savmarl.policies.algorithms import ALGORITHM_NAMES
from savmarl.vocabulary import DECISIONS, NETWORKS, SHARING


def _timed(owner: type, name: str, into: dict[str, float], key: str) -> Callable[[], None]:
    """Wrap ``owner.name`` to add its wall time to ``into[key]``; returns the undo."""
    original = getattr(owner, name)

    def wrapper(*args: Any, **kwargs: Any) -> Any:
        started = time.perf_counter()
        try:
            return original(*args, **kwargs)
        finally:
            into[key] += time.perf_counter() - started

    setattr(owner, name, wrapper)
    return lambda: setattr(owner, name, original)


def _timed_apart(
    module: Any, name: str, timers: dict[str, float], apart: dict[str, float]
) -> Callable[[], None]:
    """Wrap ``module.name`` so that its wall and CPU time land in ``apart`` and what the other
    ``timers`` counted during it is taken back out of them."""
    original = getattr(module, name)

    def wrapper(*args: Any, **kwargs: Any) -> Any:
        before = dict(timers)
        wall, cpu = time.perf_counter(), time.process_time()
        try:
            return original(*args, **kwargs)
        finally:
            for key, value in before.items():
                timers[key] = value  # the evaluation's steps and acts are not training's
            apart["evaluate_s"] += time.perf_counter() - wall
            apart["evaluate_cpu_s"] += time.process_time() - cpu

    setattr(module, name, wrapper)
    return lambda: setattr(module, name, original)


def measure(
    algorithm: str, weeks: int, scenario_name: str, decision: str, network: str,
    sharing: str = "centralised",
) -> dict[str, Any]:  # fmt: skip
    """The figures the module docstring lists."""
    import torch

    from savmarl.envs.core import EnvConfig, FleetCore
    from savmarl.experiments.bench import run_bench
    from savmarl.policies import training
    from savmarl.policies.config import LearnerConfig
    from savmarl.policies.factory import learner_for_env, make_env
    from savmarl.policies.training import train
    from savmarl.scenario import load_scenario

    torch.set_num_threads(1)
    scenario = load_scenario(scenario_name)
    bench = run_bench(scenario, weeks=1)
    config = LearnerConfig(algorithm=algorithm, weeks=weeks, network=network, sharing=sharing)
    env = EnvConfig(decision=decision)
    learner_class = type(learner_for_env(make_env(scenario, config, env), config))
    timers = {"env_step_s": 0.0, "act_s": 0.0, "observe_s": 0.0}
    apart = {"evaluate_s": 0.0, "evaluate_cpu_s": 0.0}
    undo = [
        _timed_apart(training, "evaluate_learner", timers, apart),
        _timed(FleetCore, "step", timers, "env_step_s"),
        _timed(learner_class, "act", timers, "act_s"),
        _timed(learner_class, "observe", timers, "observe_s"),
    ]
    try:
        wall, cpu = time.perf_counter(), time.process_time()
        result = train(scenario, config, env=env)
        wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
        wall, cpu = wall - apart["evaluate_s"], cpu - apart["evaluate_cpu_s"]
    finally:
        for restore in undo:
            restore()
    simulated = bench.seconds_per_week * weeks
    return {
        "scenario": scenario.name, "algorithm": algorithm, "weeks": weeks,
        "decision": decision, "network": network, "sharing": sharing,
        "bench_seconds_per_week": bench.seconds_per_week, "bench_seconds_for_weeks": simulated,
        "train_wall_s": wall, "train_cpu_s": cpu, "ratio": wall / simulated, **timers,
        "other_s": wall - sum(timers.values()), **apart,
        "first_week_reward": result.weeks[0].reward, "last_week_reward": result.weeks[-1].reward,
    }  # fmt: skip


def main(argv: list[str] | None = None) -> int:
    """Parse the options and print the figures."""
    parser = argparse.ArgumentParser(prog="python -m savmarl.experiments.train_bench")
    parser.add_argument("algorithm", choices=ALGORITHM_NAMES)
    parser.add_argument("--weeks", type=int, default=100)
    parser.add_argument("--scenario", default="atlanta21")
    parser.add_argument("--decision", default="destination", choices=DECISIONS)
    parser.add_argument("--network", default="mlp", choices=NETWORKS)
    parser.add_argument("--sharing", default="centralised", choices=SHARING)
    args = parser.parse_args(argv)
    figures = measure(
        args.algorithm, args.weeks, args.scenario, args.decision, args.network, args.sharing
    )
    print(json.dumps(figures, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
