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
from savmarl.policies import PolicyContext, fixed_policies, make_policy, policy_class
from savmarl.policies.flow import episode_clients, network_step, plan_state
from savmarl.policies.flownet import (
    Demand,
    PlanState,
    Rules,
    bound_lp,
    check_step,
    expected_demand,
    plan_lp,
)
from savmarl.scenario import load_scenario
from savmarl.sim import Simulator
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


# ---------------------------------------------------------------- the simulator's rules
def with_fares(
    scenario, fare: float = 6.0, per_km: float = 1.5, per_min: float = 0.05, surge: float = 0.5
):
    """``scenario`` with fares (a flag fall plus a price per km of the trip, ``surge`` dearer
    in odd hours), a vehicle cost per minute, and empty legs a fifth quicker than the trips."""
    surge = 1.0 + surge * (np.arange(24) % 2)
    fares = surge[:, None, None] * (fare + per_km * scenario.distance_km)
    return scenario.replace(
        fare_per_trip=fares,
        vehicle_cost_per_min=per_min,
        empty_travel_time_min=np.ascontiguousarray(0.8 * scenario.travel_time_min),
    )


def simulate(scenario, seed: int, hours: int, rules: Rules, chooser) -> float:
    """The simulated cost (minus the profit, under that objective) of ``hours`` hours under
    ``rules``, the moves of each step chosen by ``chooser(sim)`` (None: no move)."""
    sim = Simulator(scenario, step_minutes=rules.decision_min, matching=rules.matching,
                    patience=rules.patience)  # fmt: skip
    sim.reset(seed)
    total = 0.0
    for _ in range(hours * 60 // rules.decision_min):
        metrics = sim.step(np.arange(scenario.n_zones), rebalance=chooser(sim))
        total += -metrics.profit if rules.objective == "profit" else metrics.total_cost
    return total


def choosers(scenario, rules: Rules, seed: int) -> dict:
    """Ways to choose each step's moves: none, random ones, and the two flow planners'."""
    rng = np.random.default_rng(seed)
    n = scenario.n_zones

    def random_moves(sim):
        moves = np.zeros((n, n), np.int64)
        for i, parked in enumerate(sim.parked_per_zone()):
            leave = rng.binomial(parked, 0.3)
            np.add.at(moves[i], rng.choice(np.delete(np.arange(n), i), leave), 1)
        return moves

    def planner(name):
        context = PolicyContext(scenario, action_table(scenario, "all"))
        policy = policy_class(name)(context, objective=rules.objective)

        def moves(sim):
            policy.simulator = sim
            policy.act(np.zeros(3 * n, np.float32), None, {})
            return policy.last_moves

        return moves

    return {"stay": lambda sim: None, "random": random_moves,
            "flow_mpc": planner("flow_mpc"), "flow_oracle": planner("flow_oracle")}  # fmt: skip


RULES = {
    "zone matching": Rules(60, "zone", "scenario", "cost"),
    "15-minute steps, lost at the step's end": Rules(15, "radius", "step", "cost"),
    "zone matching, 20-minute steps, lost at the step's end": Rules(20, "zone", "step", "cost"),
    "profit, 30-minute steps": Rules(30, "radius", "scenario", "profit"),
    "profit, zone matching, 15-minute steps, lost at the step's end": Rules(
        15, "zone", "step", "profit"
    ),
}


@pytest.mark.parametrize("case", list(RULES))
def test_no_plan_costs_less_than_the_bound_under_the_simulators_rules(case):
    rules = RULES[case]
    scenario = with_fares(three_zones())
    hours, seed = 12, 3
    sim = Simulator(scenario, step_minutes=rules.decision_min, matching=rules.matching,
                    patience=rules.patience)  # fmt: skip
    sim.reset(seed)
    clients = sim.upcoming_requests(hours * 60 // rules.decision_min)
    bound = bound_lp(scenario, clients, step_min=10, rules=rules).value
    costs = {
        name: simulate(scenario, seed, hours, rules, chooser)
        for name, chooser in choosers(scenario, rules, seed).items()
    }
    assert min(costs.values()) >= bound, (bound, costs)
    if rules.objective == "profit":
        assert bound < 0 < -costs["flow_oracle"]  # a profit: fares beyond the costs
    else:
        assert 0 < bound


def test_zone_matching_serves_clients_only_from_their_own_zone():
    # every vehicle is parked in zone 1, every client asks in zone 0 and nothing may move:
    # under zone matching nobody can be served, and the plan pays only the parking
    scenario = tidal()
    env = fleet_v0.parallel_env(scenario=scenario, centralised=True, decision="rebalance",
                                mask_mode="info", actions="all", episode_hours=2)  # fmt: skip
    env.reset(seed=0)
    state = plan_state(env.core.sim)
    demand = expected_demand(scenario, 0, 3, 15)
    no_moves = np.zeros(0, np.int64)
    objective = {
        matching: plan_lp(
            scenario, state, demand, no_moves, no_moves, rules=Rules(matching=matching)
        ).objective  # fmt: skip
        for matching in ("radius", "zone")
    }
    assert objective["zone"] == pytest.approx(6 * 3 * 1.0)  # 6 vehicles x 3 h x $1/h
    assert objective["radius"] < objective["zone"]  # zone 1 serves zone 0 within the radius


@pytest.mark.parametrize("fare", [0.1, 20.0])
def test_the_objective_decides_whether_a_move_pays(fare):
    # zone matching; every vehicle in zone 1, every client asks in zone 0: only a relocation
    # serves them. For cost it always pays (the waits); for profit only where the fare beats
    # the relocation's driving minutes
    scenario = with_fares(tidal(), fare=fare, per_km=0.0, per_min=1.0)
    env = fleet_v0.parallel_env(scenario=scenario, centralised=True, decision="rebalance",
                                mask_mode="info", actions="all", episode_hours=2)  # fmt: skip
    env.reset(seed=0)
    state = plan_state(env.core.sim)
    demand = expected_demand(scenario, 0, 3, 15)
    sources, targets = np.array([0, 1]), np.array([1, 0])
    moves = {
        objective: plan_lp(
            scenario,
            state,
            demand,
            sources,
            targets,
            rules=Rules(matching="zone", objective=objective),
        ).moves  # fmt: skip
        for objective in ("cost", "profit")
    }
    assert moves["cost"][1, 0] >= 1
    assert (moves["profit"][1, 0] >= 1) == (fare > 10.0)
    assert moves["cost"][0].sum() == moves["profit"][0].sum() == 0


@pytest.mark.parametrize("matching", ["radius", "zone"])
def test_the_bound_on_profit_is_tight_where_staying_is_optimal(matching):
    # one busy zone, every client served at once, the same fares at every hour: nothing to
    # move, and the bound on minus the profit sits just under stay's
    rules = Rules(30, matching, "scenario", "profit")
    scenario = with_fares(one_zone(), surge=0.0)
    hours, step = 24, 5
    sim = Simulator(scenario, step_minutes=30, matching=matching)
    sim.reset(0)
    clients = sim.upcoming_requests(hours * 2)
    bound = bound_lp(scenario, clients, step_min=step, rules=rules)
    stay = simulate(scenario, 0, hours, rules, lambda sim: None)
    arrivals = sum(len(h.time) for h in clients) + scenario.fleet_size
    # as above: two free steps unparked after each arrival, legs rounded down
    slack = arrivals * 2 * step / 60 * 2.0 + arrivals * 4 / 60 * 2.0
    assert stay - slack <= bound.value <= stay < 0
    assert bound.unavoidable_wait == 0.0 and bound.fares_at_most > 0


def test_the_networks_step_divides_the_simulators():
    assert [network_step(s, 15) for s in (60, 30, 20, 15, 12, 5, 3, 1)] == [
        15, 15, 10, 15, 12, 5, 3, 1
    ]  # fmt: skip
    scenario = tidal()
    with pytest.raises(ConfigError, match="step_min"):
        Rules(decision_min=20).check(scenario, 15)
    with pytest.raises(ConfigError, match="no fares"):
        Rules(objective="profit").check(scenario, 15)
    with pytest.raises(ConfigError, match="objective"):
        Rules(objective="dollars")
    with pytest.raises(ConfigError, match="matching"):
        Rules(matching="nearest")
    context = PolicyContext(scenario, action_table(scenario, "all"))
    with pytest.raises(ConfigError, match="no fares"):
        policy_class("flow_mpc")(context, objective="profit")


def test_the_flow_planners_move_vehicles_at_every_step_of_a_short_step():
    # 15-minute steps: the plan's relocations leave at every step, not only on the hour
    scenario = tidal(rate=2.0, initial=(3, 3))
    rules = Rules(15, "radius", "scenario", "cost")
    moved_at = []
    chooser = choosers(scenario, rules, 0)["flow_oracle"]

    def record(sim):
        moves = chooser(sim)
        if moves.sum():
            moved_at.append(sim.step_index)
        return moves

    cost = simulate(scenario, 0, 12, rules, record)
    assert any(step % 4 for step in moved_at)  # some moves off the hour
    assert cost < simulate(scenario, 0, 12, rules, lambda sim: None)


def test_headroom_runs_share_env_options_and_reports_side_by_side_draw(tmp_path):
    from savmarl.experiments.headroom import plot_headroom_cells, run_headroom

    scenario = tidal(rate=2.0, initial=(3, 3))
    cells = {
        "radius": run_headroom(scenario, seeds=2, policies=("stay", "lp"), bound=False),
        "shorter radius": run_headroom(
            scenario.replace(max_pickup_min=5.0),
            seeds=2,
            policies=("stay", "lp"),
            bound=False,
            reward="total_cost",
        ),
    }
    assert "env" not in cells["radius"]  # the defaults' report is unchanged
    assert cells["shorter radius"]["env"] == {"reward": "total_cost"}
    # zone 1's vehicles no longer reach zone 0's clients: stay costs more
    stay = {
        name: cell["policies"]["stay"]["weekly_total_cost"]["mean"] for name, cell in cells.items()
    }
    assert stay["shorter radius"] > stay["radius"]
    figure = plot_headroom_cells(cells, tmp_path / "cells.png", title="tidal")
    assert figure.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_the_episodes_bound_follows_the_runs_env_options():
    # the bound of a run with 15-minute steps, zone matching and clients lost at the step's
    # end: no policy run under those options costs less
    from savmarl.envs.rollout import run_policy
    from savmarl.policies.flow import episode_bound

    scenario = tidal(rate=2.0, initial=(3, 3))
    env = {"step_minutes": 15, "matching": "zone", "patience": "step"}
    bound = episode_bound(scenario, 2, step_min=15, **env)
    for name in ("stay", "flow_oracle"):
        policy = make_policy(name, PolicyContext(scenario, action_table(scenario, "all")))
        run = run_policy(scenario, policy, seed=2, actions="all", **env)
        assert len(run.hours) == 168 * 4
        assert run.summary.total_cost >= bound.value > 0, name


@pytest.mark.parametrize(("initial", "served"), [((1, 0), 1), ((0, 1), 2)])
def test_a_pick_up_from_another_zone_keeps_the_vehicle_busy_for_its_leg(initial, served):
    # one vehicle; two clients in zone 1, in successive 4-minute steps, each lost at the end
    # of their step. From zone 1 itself the vehicle serves both (2 min to pick up, 2 min of
    # trip); from zone 0 its 10-minute leg keeps it busy past the second client's step
    fare = 10.0
    scenario = line_city(spaces=(1, 1), initial=initial).replace(
        fare_per_trip=np.full((24, 2, 2), fare), vehicle_cost_per_min=0.0, max_pickup_min=15.0
    )
    state = PlanState(
        hour_of_week=0, parked=np.array(initial, float), free_zone=np.zeros(0, np.int64),
        free_at=np.zeros(0), queued_origin=np.zeros(0, np.int64),
        queued_destination=np.zeros(0, np.int64), queued_vot=np.zeros(0),
        queued_waited=np.zeros(0),
    )  # fmt: skip
    counts = np.zeros((6, 2, 2))
    counts[0, 1, 1] = counts[1, 1, 1] = 1.0
    no_moves = np.zeros(0, np.int64)
    plan = plan_lp(
        scenario, state, Demand(counts, np.zeros((6, 2))), no_moves, no_moves, step_min=4,
        rules=Rules(decision_min=4, patience="step", objective="profit"),
    )  # fmt: skip
    profit = -plan.objective
    assert served * fare - 5.0 < profit < served * fare  # the fares less the empty km
