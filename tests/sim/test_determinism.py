"""A seed fixes a run exactly: across processes, episodes and numba's JIT, whatever the policy.

The helpers below are also imported by the subprocesses these tests start, so that every
process runs the very same code.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from savmarl.scenario import Scenario, ValueOfTime, get_builtin
from savmarl.scenario.builtins.atlanta21 import build_atlanta21
from savmarl.sim import Requests, Simulator

TESTS = Path(__file__).resolve().parent


def random_decisions(rng: np.random.Generator, n: int) -> np.ndarray:
    """Half the zones stay, the others send their vehicles to a random zone."""
    return np.where(rng.random(n) < 0.5, np.arange(n), rng.integers(0, n, n))


def run(sim: Simulator, seed: int, hours: int, decision_seed: int | None) -> list[dict]:
    """Reset ``sim`` with ``seed`` and step it; ``decision_seed=None`` means every zone stays."""
    sim.reset(seed)
    rng = None if decision_seed is None else np.random.default_rng(decision_seed)
    stay = np.arange(sim.n_zones)
    return [
        sim.step(stay if rng is None else random_decisions(rng, sim.n_zones)).as_dict()
        for _ in range(hours)
    ]


def small_scenario() -> Scenario:
    """3 zones, scarce parking and impatient clients: every kind of event happens."""
    rng = np.random.default_rng(20240601)
    n = 3
    by_hour = 1.0 + 0.5 * np.sin(np.arange(24) / 24 * 2 * np.pi)
    demand = rng.uniform(0.0, 3.0, (168, n, n)) * np.tile(by_hour, 7)[:, None, None]
    return Scenario(
        name="small3",
        zone_ids=(1, 2, 3),
        zone_names=("a", "b", "c"),
        centroids_km=rng.uniform(0, 5, (n, 2)),
        travel_time_min=rng.uniform(3.0, 25.0, (24, n, n)),
        distance_km=rng.uniform(0.5, 12.0, (n, n)),
        demand_per_hour=demand,
        parking_spaces=[2, 3, 5],
        parking_fee_per_hour=[3.0, 1.25, 0.4],
        fleet_size=8,
        initial_vehicles=[2, 3, 3],
        value_of_time=ValueOfTime("lognormal", 18.0, 0.6),
        max_wait_min=12.0,
    )


def small_run() -> dict:
    """What the subprocesses report for the small city: JIT or not, and 24 hours' metrics."""
    from savmarl.sim import kernel

    sim = Simulator(small_scenario(), start_hour=5)
    return {
        "jit": hasattr(kernel.advance_step, "signatures"),  # a numba dispatcher, not a function
        "hours": run(sim, seed=3, hours=24, decision_seed=4),
    }


def atlanta_run() -> list[dict]:
    return run(Simulator(get_builtin("atlanta21")), seed=42, hours=48, decision_seed=43)


def in_subprocess(expression: str, **env: str) -> object:
    """Evaluate ``expression`` (over this module's names) in a fresh interpreter; its JSON."""
    code = (
        f"import json, sys; sys.path.insert(0, {str(TESTS)!r}); "
        f"from test_determinism import *; print(json.dumps({expression}))"
    )
    environ = {k: v for k, v in os.environ.items() if k != "NUMBA_DISABLE_JIT"}
    result = subprocess.run(
        [sys.executable, "-c", code],
        env={**environ, **env},
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
    )
    assert result.returncode == 0, result.stderr
    return json.loads(result.stdout)


# ---------------------------------------------------------------- same seed, same run
def test_same_seed_gives_the_same_week_start_in_every_process():
    first = in_subprocess("atlanta_run()", PYTHONHASHSEED="1")
    second = in_subprocess("atlanta_run()", PYTHONHASHSEED="2")
    here = atlanta_run()
    assert len(here) == 48
    assert sum(h["relocations"] for h in here) > 0  # the decisions did something
    assert first == second
    assert first == here


def test_jit_kernel_matches_the_pure_python_kernel_exactly():
    compiled = in_subprocess("small_run()")
    interpreted = in_subprocess("small_run()", NUMBA_DISABLE_JIT="1")
    assert compiled["jit"] and not interpreted["jit"]
    hours = compiled["hours"]
    # the comparison covers every kind of event
    for kpi in ("served", "abandoned", "relocations", "cruises"):
        assert sum(h[kpi] for h in hours) > 0, kpi
    assert interpreted["hours"] == hours


# ---------------------------------------------------------------- seeds and policies
def requests_by_hour(sim: Simulator, seed: int, hours: int, decision_seed: int | None):
    sim.reset(seed)
    rng = None if decision_seed is None else np.random.default_rng(decision_seed)
    stay = np.arange(sim.n_zones)
    trace, metrics = [], []
    for _ in range(hours):
        decisions = stay if rng is None else random_decisions(rng, sim.n_zones)
        metrics.append(sim.step(decisions).as_dict())
        trace.append(sim.last_requests)
    return trace, metrics


def assert_same_requests(a: Requests, b: Requests) -> None:
    for name, x, y in zip(Requests._fields, a, b, strict=True):
        assert np.array_equal(x, y), name


@pytest.fixture(scope="module")
def atlanta_sim() -> Simulator:
    # version 1's morning peak outgrows the queue's initial ring buffer within 30 hours
    return Simulator(build_atlanta21(version="1"))


def test_different_seeds_give_different_clients(atlanta_sim):
    a, _ = requests_by_hour(atlanta_sim, 0, 3, None)
    b, _ = requests_by_hour(atlanta_sim, 1, 3, None)
    assert [len(r.time) for r in a] != [len(r.time) for r in b]
    assert not np.array_equal(a[0].time[:10], b[0].time[:10])


def test_clients_do_not_depend_on_the_policy(atlanta_sim):
    stay_trace, stay_metrics = requests_by_hour(atlanta_sim, 9, 48, None)
    moved_trace, moved_metrics = requests_by_hour(atlanta_sim, 9, 48, 10)
    for stay, moved in zip(stay_trace, moved_trace, strict=True):
        assert_same_requests(stay, moved)
    assert sum(len(r.time) for r in stay_trace) > 10_000
    # ... while the policy did change what happened
    assert sum(h["relocations"] for h in stay_metrics) == 0
    assert sum(h["relocations"] for h in moved_metrics) > 0
    assert [h["empty_km"] for h in stay_metrics] != [h["empty_km"] for h in moved_metrics]


def test_replaying_an_hour_does_not_shift_later_clients(atlanta_sim):
    trace, _ = requests_by_hour(atlanta_sim, 5, 3, None)
    atlanta_sim.reset(5)
    empty = Requests.build([], [], [], [])
    stay = np.arange(atlanta_sim.n_zones)
    atlanta_sim.step(stay, requests=empty)
    assert atlanta_sim.last_requests is empty
    for expected in trace[1:]:
        atlanta_sim.step(stay)
        assert_same_requests(atlanta_sim.last_requests, expected)


def test_reset_leaves_nothing_behind(atlanta_sim):
    """Episodes on one simulator equal episodes on fresh ones, whatever ran before."""
    scenario = atlanta_sim.scenario
    # A runs 30 hours: past a day of drawn clients and through the morning peak, whose queue
    # outgrows the initial ring buffer. B runs 12 hours, so it ends inside its first day.
    fresh_a = run(Simulator(scenario), 11, 30, 1)
    fresh_b = run(Simulator(scenario), 12, 12, 2)
    assert max(h["queued"] for h in fresh_a) > 1024
    assert fresh_a[:12] != fresh_b
    assert run(atlanta_sim, 12, 12, 2) == fresh_b
    end_of_b = [array.copy() for array in atlanta_sim.state]
    assert run(atlanta_sim, 11, 30, 1) == fresh_a
    assert run(atlanta_sim, 12, 12, 2) == fresh_b
    for name, before, after in zip(
        atlanta_sim.state._fields, end_of_b, atlanta_sim.state, strict=True
    ):
        assert np.array_equal(before, after), name
    assert run(atlanta_sim, 11, 30, 1) == fresh_a
    assert atlanta_sim.totals == {
        key: sum(h[key] for h in fresh_a) for key in ("requests", "served", "abandoned")
    }
