"""The count-moving baselines on cities whose right moves are worked out on paper, and the
oracle's promise: it reads the coming clients without changing them or drawing anything."""

from __future__ import annotations

import numpy as np
import pytest

from savmarl import ConfigError, fleet_v0
from savmarl.envs.planner import action_table
from savmarl.envs.rollout import run_policy
from savmarl.policies import PolicyContext, make_policy, policy_class
from savmarl.policies.rebalancing import BalanceLP, shares_after
from savmarl.scenario import get_builtin
from tests.cities import line_city


def tidal(rate: float = 4.0, spaces=(10, 10), initial=(0, 6)) -> PolicyContext:
    """Two zones 10 min / 5 km apart; every hour ``rate`` trips go from zone 0 to zone 1."""
    demand = np.zeros((168, 2, 2))
    demand[:, 0, 1] = rate
    scenario = line_city(spaces=spaces, initial=initial).replace(demand_per_hour=demand)
    return PolicyContext(scenario, action_table(scenario, "all"))


def line3(initial=(0, 0, 12), actions: str = "all", k: int = 2) -> PolicyContext:
    """Zones 0-1-2 on a line; 2 trips an hour from zone 0 to zone 2."""
    demand = np.zeros((168, 3, 3))
    demand[:, 0, 2] = 2.0
    scenario = line_city(spaces=(20, 20, 20), initial=initial, fees=(1.0, 1.0, 1.0))
    scenario = scenario.replace(demand_per_hour=demand)
    return PolicyContext(scenario, action_table(scenario, actions, k))


def moves(name: str, context: PolicyContext, idle, queued=None, free=None) -> list:
    n = len(idle)
    policy = make_policy(name, context)
    queued = np.zeros(n, np.int64) if queued is None else np.asarray(queued)
    free = np.full(n, 100) if free is None else np.asarray(free)
    return policy.moves(0, np.asarray(idle), queued, free).tolist()


def test_lp_sends_the_tidal_excess_back():
    # zone 1 gains 4 vehicles an hour, zone 0 loses 4: send 4 idle ones from zone 1 to zone 0
    assert moves("lp", tidal(), [0, 6]) == [[0, 0], [4, 0]]


def test_lp_respects_idle_vehicles_and_parking():
    assert moves("lp", tidal(), [0, 3]) == [[0, 0], [3, 0]]  # only 3 idle to send
    assert moves("lp", tidal(), [0, 6], free=[1, 10]) == [[0, 0], [1, 0]]  # 1 space in zone 0


def test_lp_surplus_keeps_the_need_at_home_and_sends_the_rest_where_it_reaches():
    # zone 0 needs 2 (its 2 requests an hour) and has none; zone 2 needs 0 and has 12 spare
    assert moves("lp_surplus", line3(), [0, 0, 12]) == [[0, 0, 0], [0, 0, 0], [2, 0, 0]]
    # with zone 1 holding 1 spare, the nearer spare goes first (5 km, not 10)
    assert moves("lp_surplus", line3(), [0, 1, 12]) == [[0, 0, 0], [1, 0, 0], [1, 0, 0]]
    # under "2 nearest" zone 2 reaches only zone 1: nothing can reach zone 0 from there
    assert moves("lp_surplus", line3(actions="nearest"), [0, 0, 12]) == [[0] * 3] * 3


def test_imbalance_pulls_until_the_balances_are_within_two():
    # balance: zone 0 = 0 - 12 (all expected demand) = -12, zone 1 = 0, zone 2 = +12; zone 0
    # pulls one at a time from zone 2 while zone 2's balance exceeds zone 0's + 2: 11 times
    assert moves("imbalance", line3(), [0, 0, 12]) == [[0, 0, 0], [0, 0, 0], [11, 0, 0]]


def test_the_flow_lp_balances_exactly_when_it_can():
    excess = np.array([-3.0, 0.0, 3.0])
    sources, targets = np.array([0, 1, 1, 2]), np.array([1, 0, 2, 1])  # neighbours only
    lp = BalanceLP(3, sources, targets, np.full(4, 5.0))  # 5 km a move
    flows = lp.solve(excess, np.array([0, 0, 5]), np.full(3, 9))
    # zone 1 has no idle vehicle to relay, so nothing reaches zone 0: the LP keeps slack
    # rather than park 3 in zone 1 for no gain
    assert flows.tolist() == [[0, 0, 0], [0, 0, 0], [0, 0, 0]]
    flows = lp.solve(excess, np.array([0, 3, 5]), np.full(3, 9))
    assert flows.tolist() == [[0, 0, 0], [3, 0, 0], [0, 3, 0]]  # relayed: 2 -> 1 -> 0
    assert shares_after(np.array([0, 3, 5]), flows).tolist() == pytest.approx([3 / 8, 3 / 8, 2 / 8])


def clients_seen(name: str, seed: int = 5, hours: int = 6) -> list:
    scenario = get_builtin("atlanta21")
    policy = make_policy(name, PolicyContext(scenario, action_table(scenario, "nearest", 4)))
    env = fleet_v0.parallel_env(
        centralised=True, decision=policy.decision, mask_mode="info", episode_hours=hours
    )
    observations, infos = env.reset(seed=seed)
    policy.reset(seed)
    if policy.needs_what_if:
        policy.what_if = env.core.what_if
    state = policy.rng.bit_generator.state
    seen = []
    while env.agents:
        action = policy.act(observations["planner"], None, infos["planner"])
        observations, _, _, _, infos = env.step({"planner": action})
        seen.append(env.core.sim.last_requests.time.copy())
    return seen, policy.rng.bit_generator.state == state


def test_the_oracle_changes_no_client_and_draws_nothing():
    stay, _ = clients_seen("stay")
    oracle, untouched = clients_seen("oracle")
    assert len(stay) == len(oracle)
    assert all(np.array_equal(a, b) for a, b in zip(stay, oracle, strict=True))
    assert untouched  # the oracle's own generator was never drawn from
    mpc, untouched = clients_seen("mpc")
    assert all(np.array_equal(a, b) for a, b in zip(stay, mpc, strict=True))
    assert not untouched  # mpc draws its model's clients from its own generator


def test_the_oracle_is_no_worse_than_staying_where_moving_back_pays():
    context = tidal(rate=2.0, initial=(3, 3))
    costs = {}
    for name in ("stay", "oracle"):
        runs = [run_policy(context.scenario, make_policy(name, context), weeks=1, seed=s,
                           actions="all") for s in range(2)]  # fmt: skip
        costs[name] = np.mean([run.summary.total_cost for run in runs])
    assert costs["oracle"] < costs["stay"]


def test_a_planner_without_an_env_to_simulate_is_a_clear_error():
    policy = make_policy("oracle", tidal())
    info = {
        "hour_of_week": 0,
        "zone_parked": [0, 6],
        "zone_queued": [0, 0],
        "zone_free_parking": [10, 4],
    }
    with pytest.raises(ConfigError, match="simulates plans"):
        policy.act(np.zeros(6, np.float32), None, info)


def test_a_horizon_below_one_is_refused():
    from savmarl.policies.rebalancing import LookaheadPolicy

    with pytest.raises(ConfigError, match="horizon"):
        LookaheadPolicy(tidal(), horizon=0)


def dear_and_cheap(fees=(6.0, 0.5), spaces=(20, 20)) -> PolicyContext:
    """Two zones 5 km apart; one request an hour inside zone 0, where parking is dear."""
    demand = np.zeros((168, 2, 2))
    demand[:, 0, 0] = 1.0
    scenario = line_city(spaces=spaces, initial=(10, 0), fees=fees)
    return PolicyContext(scenario.replace(demand_per_hour=demand), action_table(scenario, "all"))


def test_lp_parking_sends_the_surplus_where_the_fee_saved_beats_the_drive():
    # zone 0 keeps its 3 expected requests of the next 3 hours; its other 7 idle vehicles save
    # (6 - 0.5) $/h x 3 h = $16.50 each against a 5 km drive, so all 7 go to zone 1
    assert moves("lp_parking", dear_and_cheap(), [10, 0]) == [[0, 7], [0, 0]]
    # ... as many as zone 1 can park
    assert moves("lp_parking", dear_and_cheap(), [10, 0], free=[10, 4]) == [[0, 4], [0, 0]]
    # a saving of (1.0 - 0.9) x 3 = $0.30 does not pay for the 5 km drive ($0.50): no move
    assert moves("lp_parking", dear_and_cheap(fees=(1.0, 0.9)), [10, 0]) == [[0, 0], [0, 0]]
    # and vehicles never leave for dearer parking
    assert moves("lp_parking", dear_and_cheap(fees=(0.5, 6.0)), [10, 0]) == [[0, 0], [0, 0]]


def test_mpc_picks_the_plan_whose_simulated_cost_is_least():
    # the tidal city: zone 0 loses 2 vehicles an hour and starts with none idle; sending
    # vehicles back at the hour's start is the obvious right plan, and mpc must pick it
    context = tidal(rate=2.0, initial=(0, 6))
    policy = make_policy("mpc", context)
    env = fleet_v0.parallel_env(
        scenario=context.scenario, centralised=True, decision="rebalance", actions="all",
        mask_mode="info", episode_hours=6,
    )  # fmt: skip
    _, infos = env.reset(seed=0)
    policy.reset(0)
    policy.what_if = env.core.what_if
    policy.act(None, None, infos["planner"])
    costs = policy.last_costs
    assert len(costs) == 1 + len(policy.planners)
    assert min(costs) < costs[0]  # some plan beats standing still...
    assert policy.last_moves[1, 0] > 0  # ...and the one taken sends vehicles back to zone 0
    assert costs[int(np.argmin(costs))] == min(costs)


def test_lp_parking_needs_an_hour_at_least():
    with pytest.raises(ConfigError, match="hours"):
        policy_class("lp_parking")(tidal(), hours=0)
