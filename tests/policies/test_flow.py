"""The flow planners and the episode's network bound.

The bound's promise is checked on small cities: no policy, however it plays, costs less than
the bound on the same clients. The planners' promises: ``flow_oracle`` reads the coming clients
without changing them or drawing anything, and both move vehicles where the LP says it pays.
"""

from __future__ import annotations

import numpy as np
import pytest

from savmarl import ConfigError, fleet_v0
from savmarl.envs.parallel import FleetPlannerParallelEnv
from savmarl.envs.planner import action_table
from savmarl.envs.rollout import play_episode, policy_env_config, run_seeds
from savmarl.policies import PolicyContext, fixed_policies, make_policy
from savmarl.policies.flow import episode_clients, plan_state
from savmarl.policies.flownet import bound_lp, check_step, expected_demand, plan_lp
from savmarl.scenario import load_scenario
from tests.cities import line_city

EXAMPLES = __import__("pathlib").Path(__file__).resolve().parents[2] / "examples"


def tidal(rate: float = 4.0, spaces=(10, 10), initial=(0, 6)):
    """Two zones 10 min / 5 km apart; every hour ``rate`` trips go from zone 0 to zone 1."""
    demand = np.zeros((168, 2, 2))
    demand[:, 0, 1] = rate
    return line_city(spaces=spaces, initial=initial).replace(demand_per_hour=demand)


def three_zones(max_wait: float = 30.0):
    """Zones 0-1-2 on a line, dear parking in the middle, trips 0 -> 2 and 1 -> 0."""
    demand = np.zeros((168, 3, 3))
    demand[:, 0, 2] = 2.0
    demand[:, 1, 0] = 1.0
    demand[7:10, 1, 1] = 3.0  # a morning rush inside zone 1
    scenario = line_city(
        spaces=(20, 5, 20), initial=(0, 0, 12), fees=(1.0, 3.0, 0.5), max_wait=max_wait
    )
    return scenario.replace(demand_per_hour=demand)


def cost_of(scenario, name: str, seed: int, hours: int) -> float:
    """The simulated total cost of ``hours`` hours of policy ``name``, run as `run_policy` runs."""
    policy = make_policy(name, PolicyContext(scenario, action_table(scenario, "all")))
    config = policy_env_config(policy, None, hours, actions="all")
    env = FleetPlannerParallelEnv(scenario, config)
    episode = play_episode(env, policy, *run_seeds(seed))
    return sum(h.total_cost for h in episode.hours)


def bound_of(scenario, seed: int, hours: int, step_min: int = 20) -> float:
    clients = episode_clients(scenario, seed)[:hours]
    return bound_lp(scenario, clients, step_min=step_min).value


@pytest.mark.parametrize("city", ["tidal", "three_zones"])
def test_no_policy_costs_less_than_the_bound(city):
    scenario = tidal() if city == "tidal" else three_zones()
    hours = 24
    bound = bound_of(scenario, 0, hours)
    assert bound > 0
    for name in ("stay", "random", "lp_parking", "mpc", "oracle", "flow_mpc", "flow_oracle"):
        assert cost_of(scenario, name, 0, hours) >= bound, name


@pytest.mark.slow
@pytest.mark.parametrize("seed", [0, 1])
@pytest.mark.parametrize("city", ["tidal", "three_zones", "patient", "tiny3"])
def test_no_fixed_policy_costs_less_than_the_weeks_bound(city, seed):
    scenario = {
        "tidal": tidal,
        "three_zones": three_zones,
        "patient": lambda: three_zones(max_wait=600.0),
        "tiny3": lambda: load_scenario(EXAMPLES / "tiny3"),
    }[city]()
    bound = bound_of(scenario, seed, 168)
    costs = {name: cost_of(scenario, name, seed, 168) for name in fixed_policies()}
    assert min(costs.values()) >= bound, costs


@pytest.mark.slow
def test_a_trained_learner_costs_no_less_than_the_bound(tmp_path):
    from savmarl.envs.core import EnvConfig
    from savmarl.policies.config import LearnerConfig
    from savmarl.policies.training import train

    scenario = three_zones()
    checkpoint = tmp_path / "run.pt"
    config = LearnerConfig(algorithm="dqn", weeks=2, episode_hours=24, learning_starts=1,
                           batch_size=4)  # fmt: skip
    train(scenario, config, env=EnvConfig(actions="all"), checkpoint=checkpoint)
    context = PolicyContext(scenario, action_table(scenario, "all"), str(checkpoint))
    policy = make_policy("dqn", context)
    env = FleetPlannerParallelEnv(scenario, policy_env_config(policy, None, 24, actions="all"))
    episode = play_episode(env, policy, *run_seeds(0))
    assert sum(h.total_cost for h in episode.hours) >= bound_of(scenario, 0, 24)


def test_the_bound_counts_every_clients_shortest_wait():
    scenario = three_zones()
    clients = episode_clients(scenario, 1)[:6]
    bound = bound_lp(scenario, clients, step_min=20)
    # each client waits at least the quickest pick-up into their zone: 2 minutes, at $30/h
    assert bound.unavoidable_wait == pytest.approx(sum(len(h.time) for h in clients) * 1.0)
    assert bound.value > bound.unavoidable_wait


def test_flow_oracle_changes_no_client_and_draws_nothing():
    scenario = three_zones()
    seen = {}
    for name in ("stay", "flow_oracle", "flow_mpc"):
        policy = make_policy(name, PolicyContext(scenario, action_table(scenario, "all")))
        env = fleet_v0.parallel_env(
            scenario=scenario, centralised=True, decision=policy.decision, mask_mode="info",
            actions="all", episode_hours=30,
        )  # fmt: skip
        observations, infos = env.reset(seed=5)
        policy.reset(5)
        policy.simulator = env.core.sim
        state = policy.rng.bit_generator.state
        seen[name] = []
        while env.agents:
            action = policy.act(observations["planner"], None, infos["planner"])
            observations, _, _, _, infos = env.step({"planner": action})
            seen[name].append(env.core.sim.last_requests.time.copy())
        assert policy.rng.bit_generator.state == state  # never drew from its generator
    for name in ("flow_oracle", "flow_mpc"):
        assert all(np.array_equal(a, b) for a, b in zip(seen["stay"], seen[name], strict=True))


def test_the_plan_sends_idle_vehicles_back_against_the_tide():
    # zone 0 sends 4 clients an hour to zone 1 and has no vehicle: the plan brings some back
    scenario = tidal()
    env = fleet_v0.parallel_env(
        scenario=scenario, centralised=True, decision="rebalance", mask_mode="info",
        actions="all", episode_hours=2,
    )  # fmt: skip
    env.reset(seed=0)
    state = plan_state(env.core.sim)
    assert state.parked.tolist() == [0, 6]
    demand = expected_demand(scenario, 0, 3, 15)
    plan = plan_lp(scenario, state, demand, np.array([0, 1]), np.array([1, 0]))
    assert plan.moves[1, 0] >= 1
    assert plan.moves[0].sum() == 0 and plan.moves[1, 0] <= 6


def test_flow_oracle_beats_stay_where_moving_back_pays():
    scenario = tidal(rate=2.0, initial=(3, 3))
    costs = {name: cost_of(scenario, name, 0, 48) for name in ("stay", "flow_oracle")}
    assert costs["flow_oracle"] < costs["stay"]


def test_bad_options_are_clear_errors():
    from savmarl.policies.flow import FlowMPCPolicy

    context = PolicyContext(tidal(), action_table(tidal(), "all"))
    with pytest.raises(ConfigError, match="step_min"):
        FlowMPCPolicy(context, step_min=7)
    with pytest.raises(ConfigError, match="horizon"):
        FlowMPCPolicy(context, horizon=0)
    with pytest.raises(ConfigError, match="step_min"):
        check_step(0)
    with pytest.raises(ConfigError, match="simulator"):
        FlowMPCPolicy(context).act(np.zeros(6, np.float32), None, {})


def test_headroom_reports_the_bound_and_the_gap_closed():
    from savmarl.experiments.headroom import run_headroom

    scenario = tidal(rate=2.0, initial=(3, 3))
    report = run_headroom(scenario, seeds=2, first_seed=4, policies=("stay", "lp"))
    assert report["seed_list"] == [4, 5]
    rows = report["policies"]
    assert list(rows) == ["stay", "lp", "bound"]
    stay = np.array(rows["stay"]["weekly_total_cost_per_seed"])
    bound = np.array(rows["bound"]["weekly_total_cost_per_seed"])
    lp = np.array(rows["lp"]["weekly_total_cost_per_seed"])
    assert (bound <= lp).all() and (lp < stay).all()
    closed = rows["lp"]["gap_closed_to_bound"]["mean"]
    assert closed == pytest.approx(np.mean((stay - lp) / (stay - bound)))
    assert rows["lp"]["cost_share_of_stay"]["mean"] == pytest.approx(np.mean(lp / stay))
    assert rows["stay"]["gap_closed_to_bound"]["mean"] == 0.0
    assert "gap_closed_to_best_oracle" not in rows["lp"]  # no oracle was run


@pytest.mark.slow
def test_headroom_reads_flow_oracle_against_the_better_oracle():
    from savmarl.experiments.headroom import run_headroom

    scenario = tidal(rate=2.0, initial=(3, 3))
    report = run_headroom(scenario, seeds=2, first_seed=4, policies=("stay", "flow_oracle"))
    assert report["seed_list"] == [4, 5]
    rows = report["policies"]
    assert set(rows) == {"stay", "flow_oracle", "bound"}
    stay = np.array(rows["stay"]["weekly_total_cost_per_seed"])
    bound = np.array(rows["bound"]["weekly_total_cost_per_seed"])
    flow = np.array(rows["flow_oracle"]["weekly_total_cost_per_seed"])
    assert (bound <= flow).all() and (flow < stay).all()
    closed = rows["flow_oracle"]["gap_closed_to_bound"]["mean"]
    assert closed == pytest.approx(np.mean((stay - flow) / (stay - bound)))
    assert rows["flow_oracle"]["gap_closed_to_best_oracle"]["mean"] == pytest.approx(1.0)
    share = rows["flow_oracle"]["cost_share_of_stay"]["mean"]
    assert share == pytest.approx(np.mean(flow / stay))


def one_zone(rate: float = 3.0, fleet: int = 4):
    """One zone, its trips 2 min and 1 km: staying, every client is met by a parked vehicle
    in 2 minutes, which no policy can beat, so the bound must sit just below stay's cost."""
    city = line_city(spaces=(10,), initial=(fleet,), fees=(2.0,))
    return city.replace(demand_per_hour=np.full((168, 1, 1), rate))


@pytest.mark.parametrize("step_min", [5, 10])
def test_the_bound_is_tight_where_staying_is_optimal(step_min):
    scenario = one_zone()
    hours = 24
    clients = episode_clients(scenario, 0)[:hours]
    bound = bound_lp(scenario, clients, step_min=step_min).value
    stay = cost_of(scenario, "stay", 0, hours)
    # what the relaxation may give away: each vehicle's arrival (a drop-off, or the start) may
    # wait two steps unparked, and each trip (4 minutes) may be rounded down to a step
    arrivals = sum(len(h.time) for h in clients) + scenario.fleet_size
    slack = arrivals * 2 * step_min / 60 * 2.0 + arrivals * 4 / 60 * 2.0
    assert stay - slack <= bound <= stay


def test_savmarl_simulate_runs_flow_mpc(capsys):
    import json

    from savmarl.cli import main

    tiny3 = str(EXAMPLES / "tiny3")
    assert (
        main(["simulate", "--scenario", tiny3, "--policy", "flow_mpc", "--k", "3", "--json"]) == 0
    )
    report = json.loads(capsys.readouterr().out)
    assert report["policy"] == "flow_mpc" and report["illegal_actions"] == 0
    assert report["relocations"] > 0


@pytest.mark.slow
def test_savmarl_scenario_headroom_takes_a_first_seed_and_skips_the_bound(capsys):
    import json

    from savmarl.cli import main

    tiny3 = str(EXAMPLES / "tiny3")
    argv = ["scenario", "headroom", tiny3, "--seeds", "2", "--first-seed", "3", "--no-bound"]
    assert main([*argv, "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["seed_list"] == [3, 4]
    assert "bound" not in report["policies"]
    assert {"flow_mpc", "flow_oracle", "oracle"} <= set(report["policies"])
    closed = report["policies"]["oracle"]["gap_closed_to_best_oracle"]["mean"]
    assert closed <= 1.0 + 1e-12  # the better oracle closes all of its own gap, no more
