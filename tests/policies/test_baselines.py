"""The study's imbalance baseline and the LP baseline, on hand-built imbalances with known answers.

Observations are written by hand as the planner builds them: [demand share | fleet share |
free-parking share], one entry per zone (see `savmarl.envs.planner`).
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from savmarl import ConfigError, Scenario
from savmarl.envs.core import EnvConfig
from savmarl.envs.parallel import FleetPlannerParallelEnv
from savmarl.envs.planner import action_table
from savmarl.envs.rollout import play_episode, policy_env_config, run_policy
from savmarl.policies import POLICIES, PolicyContext, fixed_policies, list_policies, make_policy
from savmarl.policies.imbalance import ImbalancePolicy, LiteralImbalancePolicy, zone_imbalance
from savmarl.policies.lp import LPPolicy, solve_flows
from savmarl.policies.rebalancing import (
    BlockBalancePolicy,
    FluidLPPolicy,
    LookaheadPolicy,
    OraclePolicy,
    SurplusLPPolicy,
)
from savmarl.scenario import HOURS_PER_WEEK, load_scenario
from tests.cities import line_city

ALL = "all"
NEAREST = "nearest"


def city(initial: tuple[int, ...] = (3, 0, 0), origins: tuple[float, ...] = (0, 0, 1)) -> Scenario:
    """A 3-zone line city (10 min per step) with 10 spaces a zone and constant demand.

    ``origins`` are the expected requests per hour from each zone, all bound for zone 0 (or
    zone 1 from zone 0), the same in every hour of the week.
    """
    demand = np.zeros((168, 3, 3))
    for origin, rate in enumerate(origins):
        demand[:, origin, 1 if origin == 0 else 0] = rate
    base = line_city(spaces=(10, 10, 10), initial=initial, fees=(1.0, 1.0, 1.0))
    return base.replace(demand_per_hour=demand)


def context(scenario: Scenario, actions: str = ALL, k: int = 2) -> PolicyContext:
    return PolicyContext(scenario, action_table(scenario, actions, k))


def observation(demand: list[float], fleet: list[float]) -> np.ndarray:
    return np.concatenate([demand, fleet, np.ones(len(demand))]).astype(np.float32)


def mask_for(ctx: PolicyContext, movable: list[int]) -> np.ndarray:
    """The env's mask: a zone with nothing to move may only stay."""
    table = ctx.action_table
    mask = np.zeros(table.shape, np.int8)
    mask[np.asarray(movable) > 0] = 1
    mask[table == np.arange(len(table))[:, None]] = 1
    return mask


def destinations(policy, ctx: PolicyContext, obs, mask, info=None) -> list[int]:
    policy.reset(seed=0)
    actions = policy.act(obs, mask, info or {})
    return ctx.action_table[np.arange(len(actions)), actions].tolist()


# ---------------------------------------------------------------- imbalance


def test_imbalance_values_and_zero_demand():
    # (0.5 - 0.25) / 0.25 = +1; (0.3 - 0.3) / 0.3 = 0; (0.2 - 0.4) / 0.4 = -0.5
    # no demand: vehicles there are all surplus (+inf); no vehicles either: balanced (0)
    imbalance = zone_imbalance([0.5, 0.3, 0.2, 0.0, 0.1], [0.25, 0.3, 0.4, 0.0, 0.0])
    np.testing.assert_allclose(imbalance, [1.0, 0.0, -0.5, 0.0, np.inf])


def test_deficit_rule_sends_surplus_to_the_demand_and_literal_rule_does_not():
    ctx = context(city())
    # all vehicles in zone 0, all demand in zone 2: zone 0 is at +inf, zone 2 at -100%
    obs = observation([0, 0, 1], [1, 0, 0])
    mask = mask_for(ctx, [3, 0, 0])
    assert destinations(ImbalancePolicy(ctx), ctx, obs, mask) == [2, 1, 2]
    # literally, zone 0 is the destination: it keeps its vehicles, nobody else has any
    assert destinations(LiteralImbalancePolicy(ctx), ctx, obs, mask) == [0, 1, 2]


def test_the_two_rules_move_vehicles_in_opposite_directions():
    ctx = context(city())
    # zone 0: vehicles, no demand (+inf); zone 2: half the fleet for all the demand (-50%)
    obs = observation([0, 0, 1], [0.5, 0, 0.5])
    mask = mask_for(ctx, [2, 0, 2])
    assert destinations(ImbalancePolicy(ctx), ctx, obs, mask) == [2, 1, 2]
    assert destinations(LiteralImbalancePolicy(ctx), ctx, obs, mask) == [0, 1, 0]


@pytest.mark.parametrize("rule", ["deficit", "literal"])
def test_zones_inside_the_band_stay_and_just_outside_move(rule):
    ctx = context(city(initial=(2, 2, 0)))
    mask = mask_for(ctx, [2, 2, 0])
    policy = ImbalancePolicy(ctx, rule=rule)
    # imbalances +8% and -8%: inside the 10% band
    assert destinations(policy, ctx, observation([0.5, 0.5, 0], [0.54, 0.46, 0]), mask) == [0, 1, 2]
    # +12% and -12%: the surplus zone 0 sends to 1 (deficit rule), or 1 to 0 (literal)
    moved = destinations(policy, ctx, observation([0.5, 0.5, 0], [0.56, 0.44, 0]), mask)
    assert moved == ([1, 1, 2] if rule == "deficit" else [0, 0, 2])


def test_the_mask_and_the_action_table_are_respected():
    ctx = context(city())
    obs = observation([0, 0.3, 0.7], [1, 0, 0])  # zone 0 in surplus, zones 1 and 2 in deficit
    policy = ImbalancePolicy(ctx)
    # zone 0 may not move this hour: it stays
    assert destinations(policy, ctx, obs, mask_for(ctx, [0, 0, 0])) == [0, 1, 2]
    # zone 0 may go to zone 1 but not to zone 2
    mask = mask_for(ctx, [3, 0, 0])
    mask[0, 2] = 0
    assert destinations(policy, ctx, obs, mask) == [1, 1, 2]
    # with the 2 nearest zones, zone 2 is out of reach whatever its deficit
    near = context(city(), NEAREST, k=2)
    assert destinations(ImbalancePolicy(near), near, obs, mask_for(near, [3, 0, 0])) == [1, 1, 2]
    only_far = observation([0, 0, 1], [1, 0, 0])  # the only deficit zone is out of reach
    assert destinations(ImbalancePolicy(near), near, only_far, mask_for(near, [3, 0, 0]))[0] == 0


def test_destinations_are_drawn_in_proportion_to_the_deficit():
    ctx = context(city())
    obs = observation([0, 0.3, 0.7], [1, 0, 0])  # zone 1 lacks 30% of the fleet, zone 2 70%
    mask = mask_for(ctx, [3, 0, 0])
    policy = ImbalancePolicy(ctx)
    policy.reset(seed=1)
    picks = np.array([policy.act(obs, mask, {})[0] for _ in range(2000)])
    assert set(picks) == {1, 2}
    assert np.mean(picks == 2) == pytest.approx(0.7, abs=0.04)
    uniform = ImbalancePolicy(ctx, weighting="uniform")
    uniform.reset(seed=1)
    picks = np.array([uniform.act(obs, mask, {})[0] for _ in range(2000)])
    assert np.mean(picks == 2) == pytest.approx(0.5, abs=0.04)


def test_invalid_options_raise_config_errors():
    ctx = context(city())
    for options in ({"rule": "push"}, {"weighting": "size"}, {"threshold": 0.0}):
        with pytest.raises(ConfigError):
            ImbalancePolicy(ctx, **options)
    with pytest.raises(ConfigError):
        LPPolicy(ctx, conversion="round")


# ---------------------------------------------------------------- LP


def shortcut_city() -> Scenario:
    """The 3-zone line city with a shortcut: 0-1 and 1-2 take 10 min, 0-2 only 15."""
    scenario = city(initial=(3, 1, 0), origins=(1, 1, 2))
    minutes = np.array([[2.0, 10.0, 15.0], [10.0, 2.0, 10.0], [15.0, 10.0, 2.0]])
    return scenario.replace(travel_time_min=np.broadcast_to(minutes, (24, 3, 3)))


def test_lp_finds_the_optimal_flows_worked_out_by_hand():
    # supply s = (3, 1, 0); need = expected requests (1, 1, 2); already sum(t) = sum(s) = 4.
    # Zone 2 needs 2 and only zones 0 and 1 can send. Let a = x_12 in [0, 1]; zone 1 then needs
    # a from zone 0 and zone 2 gets 2 - a from zone 0:
    #   cost = 10 a (1->2) + 10 a (0->1) + 15 (2 - a) (0->2) = 30 + 5 a, minimal at a = 0.
    # So x_00 = 1, x_02 = 2, x_11 = 1, cost 30, nothing unmet.
    minutes = shortcut_city().travel_time_min[0].copy()
    np.fill_diagonal(minutes, 0.0)
    flows, unmet = solve_flows(
        np.array([3, 1, 0]), np.array([1.0, 1.0, 2.0]), minutes, np.ones((3, 3), bool)
    )
    np.testing.assert_allclose(flows, [[1, 0, 2], [0, 1, 0], [0, 0, 0]], atol=1e-9)
    np.testing.assert_allclose(unmet, 0, atol=1e-9)
    # as a policy: zone 0's largest flow is to zone 2 (2 of its 3); zone 1 keeps its vehicle
    ctx = context(shortcut_city())
    policy = LPPolicy(ctx)
    info = {"zone_movable": np.array([3, 1, 0]), "zone_waiting": np.zeros(3, int)}
    obs = observation([0.25, 0.25, 0.5], [0.75, 0.25, 0])
    assert destinations(policy, ctx, obs, mask_for(ctx, [3, 1, 0]), info) == [2, 1, 2]
    assert policy.last_unmet == pytest.approx(0.0, abs=1e-9)


def test_lp_targets_scale_need_including_waiting_clients_to_the_supply():
    ctx = context(city(origins=(0, 0, 0)))  # no expected demand at all
    policy = LPPolicy(ctx)
    # 2 movable vehicles in zone 0 and 3 clients waiting in zone 2: t = (0, 0, 3) * 2 / 3
    np.testing.assert_allclose(
        policy.targets(0, np.array([2, 0, 0]), np.array([0, 0, 3])), [0, 0, 2]
    )
    info = {"zone_movable": np.array([2, 0, 0]), "zone_waiting": np.array([0, 0, 3])}
    obs = observation([0, 0, 0], [1, 0, 0])
    assert destinations(policy, ctx, obs, mask_for(ctx, [2, 0, 0]), info) == [2, 1, 2]


def test_lp_respects_the_action_table_and_records_what_it_cannot_reach():
    near = context(city(initial=(4, 0, 0), origins=(0, 0, 4)), NEAREST, k=2)
    policy = LPPolicy(near)
    obs = observation([0, 0, 1], [1, 0, 0])
    info = {"zone_movable": np.array([4, 0, 0]), "zone_waiting": np.zeros(3, int)}
    # zone 0 reaches only itself and zone 1, which needs nothing: all 4 stay, 4 unmet in zone 2
    assert destinations(policy, near, obs, mask_for(near, [4, 0, 0]), info) == [0, 1, 2]
    assert policy.last_flows[0, 2] == 0
    assert policy.last_unmet == pytest.approx(4.0)
    assert policy.total_unmet == pytest.approx(4.0)
    # with every zone in reach, the same hour sends zone 0 to zone 2
    full = context(near.scenario, ALL)
    assert destinations(LPPolicy(full), full, obs, mask_for(full, [4, 0, 0]), info)[0] == 2


def test_lp_flow_conversion_largest_and_sampled():
    # supply 3 in zone 0; targets (0, 2, 1): flows 0->1 = 2 and 0->2 = 1, nothing stays
    ctx = context(city(origins=(0, 2, 1)))
    info = {"zone_movable": np.array([3, 0, 0]), "zone_waiting": np.zeros(3, int)}
    obs = observation([0, 2 / 3, 1 / 3], [1, 0, 0])
    mask = mask_for(ctx, [3, 0, 0])
    assert destinations(LPPolicy(ctx), ctx, obs, mask, info)[0] == 1
    sampled = LPPolicy(ctx, conversion="sample")
    sampled.reset(seed=2)
    picks = np.array([sampled.act(obs, mask, info)[0] for _ in range(600)])
    assert set(picks) == {1, 2}
    assert np.mean(picks == 1) == pytest.approx(2 / 3, abs=0.06)


def test_lp_reads_the_hour_of_week_from_the_info_and_the_observation():
    scenario = city()
    demand = scenario.demand_per_hour.copy()
    demand[7] = 0.0
    demand[7, 1, 0] = 5.0  # only hour 7 (Monday 07:00) has its demand in zone 1
    policy = LPPolicy(context(scenario.replace(demand_per_hour=demand)))
    obs_hour_7 = observation([0, 1, 0], [1, 0, 0])
    assert policy.hour_of_week(obs_hour_7, {"hour_of_week": 6}) == 6  # the info's clock wins
    assert policy.hour_of_week(obs_hour_7, {"hour_of_week": 167}) == 167
    assert policy.hour_of_week(obs_hour_7, {}) == 7  # no clock: the matching hour
    assert policy.hour_of_week(observation([0, 0, 1], [1, 0, 0]), {}) == 0


def test_a_solver_failure_is_an_error_not_a_silent_stay(monkeypatch):
    import scipy.optimize

    class Failed:
        status, message = 4, "numerical difficulties"

    monkeypatch.setattr(scipy.optimize, "linprog", lambda *args, **kwargs: Failed())
    with pytest.raises(RuntimeError, match="numerical difficulties"):
        solve_flows(np.array([1, 0]), np.array([0.0, 1.0]), np.ones((2, 2)), np.ones((2, 2), bool))


# ---------------------------------------------------------------- runs


def test_registered_names_resolve():
    ctx = context(city())
    expected = {
        "imbalance_destination": ImbalancePolicy, "imbalance_literal": LiteralImbalancePolicy,
        "lp_destination": LPPolicy, "imbalance": BlockBalancePolicy, "lp": FluidLPPolicy,
        "lp_surplus": SurplusLPPolicy, "mpc": LookaheadPolicy, "oracle": OraclePolicy,
    }  # fmt: skip
    assert set(expected) <= set(list_policies())
    for name, kind in expected.items():
        policy = make_policy(name, ctx)
        assert type(policy) is kind and policy.name == name
    assert make_policy("imbalance_literal", ctx).rule == "literal"


@pytest.mark.parametrize("name", ["imbalance_destination", "lp_destination"])
def test_a_fleet_of_three_still_relocates(name):
    # 3 vehicles parked in zone 0, all demand in zone 2 (1 request an hour). A rule on whole
    # vehicles (a threshold of 5, or targets rounded down) would never move one of them.
    scenario = city(initial=(3, 0, 0), origins=(0, 0, 1))
    policy = make_policy(name, context(scenario))
    # in the study's reading, for which these baselines were written: parked vehicles follow
    result = run_policy(scenario, policy, weeks=1, seed=0, actions=ALL, move_parked=True)
    # the first hour already sends all three to zone 2 (and the one that drops its client back
    # in zone 0 again)
    assert result.hours[0].relocations >= 3
    assert result.summary.relocations > 3


def one_way_city() -> Scenario:
    """Most requests go from zone 0 to zone 2, so vehicles pile up in zone 2 unless moved back."""
    demand = np.zeros((168, 3, 3))
    demand[:, 0, 2] = 4.0
    demand[:, 1, 0] = 0.2
    demand[:, 2, 1] = 0.2
    base = line_city(spaces=(10, 10, 10), initial=(4, 0, 0), fees=(1.0, 1.0, 1.0))
    return base.replace(demand_per_hour=demand)


def test_both_baselines_beat_stay_where_relocation_clearly_helps():
    # Under "stay" the 4 vehicles park in zone 2 after each trip and the next client in zone 0
    # waits 20 min for one; sending zone 2's vehicles back to zone 0 cuts that to 2 min.
    scenario = one_way_city()
    ctx = context(scenario)

    def mean_reward(name: str) -> float:
        runs = [
            run_policy(scenario, make_policy(name, ctx), weeks=1, seed=seed, actions=ALL)
            for seed in range(3)
        ]
        return float(np.mean([run.weekly_rewards[0] for run in runs]))

    stay = mean_reward("stay")  # negative: a reward above 0.7 * stay costs 30% less
    assert mean_reward("imbalance_destination") > 0.7 * stay
    assert mean_reward("lp_destination") > 0.7 * stay
    # the literal rule sends vehicles to where they pile up, and gains nothing
    assert mean_reward("imbalance_literal") < 0.95 * stay


@pytest.mark.parametrize("name", ["imbalance", "lp"])
def test_savmarl_simulate_runs_the_baselines(name):
    command = [sys.executable, "-m", "savmarl.cli", "simulate", "--policy", name, "--json"]
    result = subprocess.run(command, capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr
    report = json.loads(result.stdout)
    assert report["policy"] == name and report["illegal_actions"] == 0
    assert report["relocations"] > 0
    assert report["generated"] == report["served"] + report["abandoned"] + report["still_waiting"]


TINY3 = Path(__file__).resolve().parents[2] / "examples" / "tiny3"


@pytest.mark.parametrize(
    "name", [name for name in fixed_policies() if not POLICIES[name].draws and name != "random"]
)
def test_a_policy_registered_as_drawing_nothing_plays_alike_under_any_seed(name):
    # exp2 plays such a reference once rather than once per seed: the flag must be true
    scenario = load_scenario(str(TINY3))
    ctx = context(scenario, NEAREST, 2)
    config = policy_env_config(make_policy(name, ctx), EnvConfig(k=2), HOURS_PER_WEEK)
    env = FleetPlannerParallelEnv(scenario, config)
    episodes = [play_episode(env, make_policy(name, ctx), 7, seed) for seed in (1, 2)]
    assert [h.relocations for h in episodes[0].hours] == [h.relocations for h in episodes[1].hours]
    assert episodes[0].reward == episodes[1].reward
