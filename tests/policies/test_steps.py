"""Every baseline at decision steps shorter than an hour and in short episodes.

A step of ``step_minutes`` expects that share of its hour's demand; windows given in hours
(``lp_parking``'s, ``mpc``'s) stay hours, counted in steps. At 60-minute steps every number
is the hourly one (the goldens and the other baseline tests hold it).
"""

from __future__ import annotations

import numpy as np
import pytest

from savmarl import ConfigError, Scenario
from savmarl.envs.core import EnvConfig
from savmarl.envs.parallel import FleetPlannerParallelEnv
from savmarl.envs.planner import action_table
from savmarl.envs.rollout import play_episode, policy_env_config
from savmarl.policies import PolicyContext, fixed_policies, make_policy
from savmarl.policies.base import expected_requests, step_clock, steps_in_hours
from savmarl.policies.rebalancing import LookaheadPolicy, ParkingLPPolicy
from savmarl.sim import summarize
from tests.cities import line_city


def busy_city() -> Scenario:
    """A 3-zone line city whose demand changes by the hour, with vehicles to move."""
    hours = np.arange(168)
    demand = np.zeros((168, 3, 3))
    demand[:, 0, 2] = 2.0 + (hours % 24 >= 12) * 4.0  # an afternoon peak out of zone 0
    demand[:, 2, 1] = 1.0 + (hours % 3)  # a rate that changes every hour
    demand[:, 1, 0] = 1.5
    base = line_city(spaces=(6, 6, 6), initial=(2, 2, 2), fees=(3.0, 1.0, 0.5))
    return base.replace(demand_per_hour=demand)


def play(name: str, scenario: Scenario, seed: int = 3, **options) -> tuple[list, float]:
    """One episode of the baseline ``name`` on the planner env of ``options``."""
    config = EnvConfig(actions="all", **options)
    table = action_table(scenario, "all")
    policy = make_policy(name, PolicyContext(scenario, table, step_minutes=config.step_minutes))
    env = FleetPlannerParallelEnv(scenario, policy_env_config(policy, config, None))
    episode = play_episode(env, policy, seed, seed + 1)
    return episode.hours, episode.reward


@pytest.mark.parametrize("name", fixed_policies())
@pytest.mark.parametrize(
    "options",
    [{"step_minutes": 5, "episode_steps": 12 * 12}, {"step_minutes": 15, "episode_steps": 20}],
    ids=["5-minute steps, 12 hours", "20 steps of 15 minutes"],
)
def test_every_baseline_runs_per_step_and_accounts_for_every_client(name, options):
    scenario = busy_city()
    hours, reward = play(name, scenario, **options)
    assert len(hours) == options["episode_steps"]
    summary = summarize(hours, scenario.fleet_size, options["step_minutes"])
    assert summary.requests > 0
    assert summary.served > 0
    assert summary.served + summary.abandoned + summary.waiting_at_end == summary.requests
    assert np.isfinite(reward) and np.isfinite(summary.total_cost)
    # the clients are the demand's, whatever the policy: the same as under stay
    stay = summarize(play("stay", scenario, **options)[0], scenario.fleet_size)
    assert summary.requests == stay.requests


def test_a_step_expects_its_share_of_the_hours_demand():
    rates = busy_city().demand_per_hour
    hour = expected_requests(rates, 13, 0, 60)
    assert np.shares_memory(hour, rates) and np.array_equal(hour, rates[13])  # its own numbers
    steps = [expected_requests(rates, 13, minute, 5) for minute in range(0, 60, 5)]
    np.testing.assert_allclose(np.sum(steps, axis=0), rates[13])
    np.testing.assert_allclose(steps[4], rates[13] / 12)
    # a window from the middle of an hour takes the parts of the hours it covers
    window = expected_requests(rates, 11, 30, 120)
    np.testing.assert_allclose(window, rates[11] / 2 + rates[12] + rates[13] / 2)
    # the week wraps
    np.testing.assert_allclose(expected_requests(rates, 167, 0, 120), rates[167] + rates[0])


def test_lp_parking_keeps_the_need_of_three_hours_from_the_steps_start():
    scenario = busy_city()
    table = action_table(scenario, "all")
    hourly = ParkingLPPolicy(PolicyContext(scenario, table))
    fine = ParkingLPPolicy(PolicyContext(scenario, table, step_minutes=5))
    rates = scenario.demand_per_hour
    # the parking LP is what follows the need: read the need through the surplus LP's input
    seen: list[np.ndarray] = []

    def surplus(self_surplus, shortage):
        seen.append(self_surplus)
        return np.zeros((3, 3), np.int64)

    idle, queued, free = np.array([20, 0, 0]), np.zeros(3, np.int64), np.array([6, 6, 6])
    for policy in (hourly, fine):
        policy._lp.solve = surplus
        policy._parking.solve = lambda left, room: np.zeros((3, 3), np.int64)
    hourly.moves(10, idle, queued, free)
    fine.moves(10, idle, queued, free, minute=30)
    need_hourly = np.ceil((rates[10] + rates[11] + rates[12]).sum(axis=1) - 1e-9)
    need_fine = np.ceil((rates[10] / 2 + rates[11] + rates[12] + rates[13] / 2).sum(axis=1) - 1e-9)
    np.testing.assert_array_equal(seen[0], np.maximum(idle - need_hourly, 0))
    np.testing.assert_array_equal(seen[1], np.maximum(idle - need_fine, 0))


@pytest.mark.parametrize(("minutes", "steps"), [(60, 3), (30, 6), (5, 36), (1, 180)])
def test_mpc_simulates_its_three_hours_in_steps(minutes, steps):
    scenario = busy_city()
    policy = LookaheadPolicy(
        PolicyContext(scenario, action_table(scenario, "all"), step_minutes=minutes)
    )
    assert policy.horizon == 3
    assert policy.horizon_steps == steps == steps_in_hours(3, minutes)
    asked: list[int] = []

    def what_if(plans, window, rng):
        asked.append(window)
        return [0.0] * len(plans)

    policy.what_if = what_if
    idle = np.array([2, 2, 2])
    policy.moves(0, idle, np.zeros(3, np.int64), np.array([6, 6, 6]))
    assert asked == [steps]


def test_mpc_in_the_env_simulates_the_window_from_the_coming_step():
    scenario = busy_city()
    config = EnvConfig(actions="all", step_minutes=10, episode_steps=4)
    table = action_table(scenario, "all")
    policy = make_policy("oracle", PolicyContext(scenario, table, step_minutes=10))
    env = FleetPlannerParallelEnv(scenario, policy_env_config(policy, config, None))
    _, infos = env.reset(seed=1)
    policy.reset(0)
    steps = []
    original = env.core.what_if

    def counted(plans, window, rng):
        steps.append(window)
        return original(plans, window, rng)

    policy.what_if = counted
    while env.agents:
        info = infos["planner"]
        action = policy.act(None, np.stack(info[env.core.mask_key]), info)
        *_, infos = env.step({"planner": action})
    assert steps == [18, 18, 18, 18]


def test_a_policy_refuses_a_step_that_does_not_divide_the_hour():
    scenario = busy_city()
    table = action_table(scenario, "all")
    for minutes in (7, 0, 90, 2.5):
        with pytest.raises(ConfigError, match="step_minutes"):
            PolicyContext(scenario, table, step_minutes=minutes)


def test_the_clock_of_a_step_comes_from_the_info():
    assert step_clock({"hour_of_week": 5}, 60) == (5, 0)
    assert step_clock({"hour_of_week": 5, "minute_of_hour": 45}, 15) == (5, 45)
    # a policy built for hourly steps in an env of 15-minute steps
    with pytest.raises(ConfigError, match="step_minutes"):
        step_clock({"hour_of_week": 5, "minute_of_hour": 45}, 60)


@pytest.mark.parametrize("name", ["lp", "lp_surplus", "imbalance", "lp_parking", "mpc"])
def test_a_count_baseline_expects_the_coming_steps_share_of_the_hour(name):
    scenario = busy_city()
    table = action_table(scenario, "all")
    rates = scenario.demand_per_hour
    policy = make_policy(name, PolicyContext(scenario, table, step_minutes=20))
    np.testing.assert_allclose(policy.coming(13, 40), rates[13] / 3)
    hourly = make_policy(name, PolicyContext(scenario, table)).coming(13)
    assert np.shares_memory(hourly, rates) and np.array_equal(hourly, rates[13])  # as it was


def test_lp_destination_shares_the_fleet_by_the_steps_need():
    scenario = busy_city()
    table = action_table(scenario, "all")
    hourly = make_policy("lp_destination", PolicyContext(scenario, table))
    fine = make_policy("lp_destination", PolicyContext(scenario, table, step_minutes=6))
    movable, waiting = np.array([6.0, 0.0, 0.0]), np.array([0.0, 3.0, 0.0])
    expected = scenario.demand_per_hour[12].sum(axis=1)
    for policy, need in ((hourly, expected + waiting), (fine, expected / 10 + waiting)):
        np.testing.assert_allclose(policy.targets(12, movable, waiting), need * 6 / need.sum())


def test_lp_destination_weighs_moves_by_the_empty_legs_times(monkeypatch):
    import savmarl.policies.lp as lp_module

    scenario = busy_city()
    empty = np.array(scenario.travel_time_min) * 0.5
    costs = []

    def solve(supply, target, cost, allowed):
        costs.append(cost)
        return np.diag(supply), np.zeros(len(supply))

    monkeypatch.setattr(lp_module, "solve_flows", solve)
    table = action_table(scenario, "all")
    info = {"hour_of_week": 30, "zone_movable": [2, 2, 2], "zone_waiting": [0, 1, 0]}
    mask = np.ones(table.shape, np.int8)
    for city in (scenario, scenario.replace(empty_travel_time_min=empty)):
        make_policy("lp_destination", PolicyContext(city, table)).act(None, mask, info)
    off_diagonal = ~np.eye(3, dtype=bool)
    np.testing.assert_allclose(costs[0][off_diagonal], scenario.travel_time_min[6][off_diagonal])
    np.testing.assert_allclose(costs[1][off_diagonal], empty[6][off_diagonal])
