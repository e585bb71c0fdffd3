"""The decision objects (`savmarl.envs.decisions`): each one is what the env does.

Every env and learner asks a `Decision` for its action's spaces, mask, conversion and form;
these tests check each object against the envs built on it, and that no source outside
decisions.py tells the decisions apart by comparing their names.
"""

from __future__ import annotations

import pickle
from pathlib import Path

import numpy as np
import pytest
from gymnasium import spaces

from savmarl import ConfigError, fleet_v0
from savmarl.envs import EnvConfig, FleetPlannerEnv
from savmarl.envs.decisions import (
    DECISION_MODES,
    Decision,
    HourPlan,
    decision_mode,
    decisions_where,
)
from savmarl.envs.planner import action_mask, stay_actions
from savmarl.vocabulary import DECISIONS
from tests.name_scan import name_comparisons, name_comparisons_under

pytestmark = pytest.mark.filterwarnings("ignore::UserWarning")  # upstream style advice

ROOT = Path(__file__).resolve().parents[2]
DECISIONS_MOVING_PARKED = decisions_where("allows_move_parked")
N, K = 21, 4  # atlanta21, the envs' default scenario, with its k = 4 nearest zones


def _random_action(mode: Decision, rng: np.random.Generator) -> np.ndarray:
    """A joint action of ``mode``'s planner form, with some illegal entries."""
    if mode.discrete:
        return rng.integers(-1, K + 1, N)  # -1 and K are out of range: stay
    action = rng.random(mode.planner_space(N, K).shape)
    action[rng.random(action.shape) < 0.1] = np.nan
    return action


# ---------------------------------------------------------------- the registry
def test_every_decision_name_has_one_object():
    assert tuple(DECISION_MODES) == DECISIONS
    for name, mode in DECISION_MODES.items():
        assert isinstance(mode, Decision) and mode.name == name
        assert decision_mode(name) is mode
        assert pickle.loads(pickle.dumps(mode)) is mode  # a pickled env keeps the shared one
    with pytest.raises(ConfigError, match="decision"):
        decision_mode("teleport")


def test_the_core_holds_its_configs_decision():
    for name in DECISIONS:
        env = fleet_v0.parallel_env(decision=name, centralised=True)
        assert env.core.decision is DECISION_MODES[name]
        assert pickle.loads(pickle.dumps(env)).core.decision is DECISION_MODES[name]


# ---------------------------------------------------------------- spaces and masks
@pytest.mark.parametrize("name", DECISIONS)
@pytest.mark.parametrize("mask_mode", ["dict", "info"])
def test_the_zone_envs_spaces_and_masks_are_the_decisions(name, mask_mode):
    mode = decision_mode(name)
    env = fleet_v0.parallel_env(decision=name, mask_mode=mask_mode)
    assert env.core.mask_key == mode.mask_key
    observations, infos = env.reset(seed=0)
    for agent in env.possible_agents:
        assert env.action_space(agent) == mode.zone_space(K)
    agent = env.possible_agents[0]
    if mask_mode == "dict":
        space = env.observation_space(agent)
        assert set(space.spaces) == {"observation", mode.mask_key}
        assert space[mode.mask_key] == mode.zone_mask_space(K)
        mask = observations[agent][mode.mask_key]
    else:
        assert set(infos[agent]) & {"action_mask", "choice_mask"} == {mode.mask_key}
        mask = infos[agent][mode.mask_key]
    assert mode.zone_mask_space(K).contains(mask)
    table, sim = env.core.table, env.core.sim
    parked = mode.parked_move(env.config.move_parked)
    assert np.array_equal(mask, action_mask(sim, table, parked)[0])


@pytest.mark.parametrize("name", DECISIONS)
@pytest.mark.parametrize("mask_mode", ["dict", "info"])
def test_the_planners_spaces_and_masks_are_the_decisions(name, mask_mode):
    mode = decision_mode(name)
    env = fleet_v0.parallel_env(decision=name, mask_mode=mask_mode, centralised=True)
    observations, infos = env.reset(seed=0)
    assert env.action_space("planner") == mode.planner_space(N, K)
    if mask_mode == "dict":
        space = env.observation_space("planner")
        assert space[mode.mask_key] == mode.planner_mask_space(N, K)
        mask = observations["planner"][mode.mask_key]
    else:
        mask = infos["planner"][mode.mask_key]
        assert np.array_equal(infos["planner"][mode.mask_key + "_array"], np.stack(mask))
    assert mode.planner_mask_space(N, K).contains(mask)
    parked = mode.parked_move(env.config.move_parked)
    assert np.array_equal(np.stack(mask), action_mask(env.core.sim, env.core.table, parked))


@pytest.mark.parametrize("name", DECISIONS)
def test_the_gymnasium_planners_spaces_are_the_decisions(name):
    mode = decision_mode(name)
    env = FleetPlannerEnv(decision=name)
    _, info = env.reset(seed=0)
    assert env.action_space == mode.planner_space(N, K)
    assert mode.planner_mask_space(N, K).contains(info[mode.mask_key])


@pytest.mark.parametrize("name", DECISIONS)
def test_the_learners_view_of_the_action_matches_its_spaces(name):
    mode = decision_mode(name)
    zone, planner = mode.zone_space(K), mode.planner_space(N, K)
    assert mode.discrete == isinstance(zone, spaces.Discrete)
    assert mode.discrete == isinstance(planner, spaces.MultiDiscrete)
    assert mode.mask_key == ("action_mask" if mode.discrete else "choice_mask")
    if mode.discrete:
        assert zone.n == mode.zone_width(K) == K
        assert tuple(planner.nvec) == (K,) * N
    else:
        assert zone.shape == (mode.zone_width(K),)
        # the planner stacks the zones' actions; one number each when one simplex over zones
        width = () if mode.zone_width(K) == 1 else (mode.zone_width(K),)
        assert planner.shape == (N, *width)
        assert mode.simplex_over_zones == (planner.shape == (N,))
    assert mode.has_stay != mode.simplex_over_zones  # a share of the fleet has no "stay"


def test_each_decisions_properties():
    destination, distribution, rebalance = (DECISION_MODES[name] for name in DECISIONS)
    assert (destination.discrete, distribution.discrete, rebalance.discrete) == (1, 0, 0)
    assert [m.zone_width(K) for m in DECISION_MODES.values()] == [K, K, 1]
    assert decisions_where("discrete") == ("destination",)
    assert decisions_where("allows_move_parked") == ("destination",)
    assert decisions_where("simplex_over_zones") == ("rebalance",)
    assert decisions_where("has_stay") == ("destination", "distribution")
    assert [m.parked_move(False) for m in DECISION_MODES.values()] == [False, False, True]
    assert destination.parked_move(True)


@pytest.mark.parametrize("name", DECISIONS)
def test_move_parked_is_allowed_where_the_decision_says(name):
    mode = decision_mode(name)
    if mode.allows_move_parked:
        config = EnvConfig(decision=name, move_parked=True)
        env = fleet_v0.parallel_env(config=config)
        assert env.core._parked_move == mode.parked_move(True)
    else:
        with pytest.raises(ConfigError, match="False unless decision='destination'"):
            EnvConfig(decision=name, move_parked=True)


# ---------------------------------------------------------------- actions and conversion
@pytest.mark.parametrize("name", DECISIONS)
def test_no_action_and_malformed_actions_are_the_decisions(name):
    mode = decision_mode(name)
    env = fleet_v0.parallel_env(decision=name, centralised=True)
    env.reset(seed=0)
    core = env.core
    missing = mode.no_action(N, K)
    np.testing.assert_array_equal(core.no_action(), missing)
    for malformed in (None, "stay", np.zeros(N + 1), [[1, 2], [3]]):
        np.testing.assert_array_equal(core.planner_actions(malformed), missing)
        np.testing.assert_array_equal(mode.planner_action(malformed, N, K), missing)
    past_the_last = [K] if mode.discrete else []  # a share of K is a legal form
    for malformed in [None, "stay", np.zeros(K + 1), *past_the_last]:
        zone = mode.zone_action(malformed, K)
        np.testing.assert_array_equal(core.zone_action(malformed), zone)
        np.testing.assert_array_equal(zone, missing[0])
    *_, infos = env.step({})  # no action at all: every zone's is missing, and illegal
    assert infos["planner"]["illegal_actions"] == N


@pytest.mark.parametrize("name", DECISIONS)
def test_the_stay_action_is_legal_and_moves_no_vehicle(name):
    mode = decision_mode(name)
    env = fleet_v0.parallel_env(decision=name, centralised=True)
    env.reset(seed=0)
    core = env.core
    stay = mode.stay_action(core.table)
    assert mode.planner_space(N, K).contains(stay.astype(mode.planner_space(N, K).dtype))
    plan = mode.plan(core.sim, core.table, stay, core.mask(), flow=core._flow)
    assert isinstance(plan, HourPlan) and plan.illegal == 0
    if plan.routing.ndim == 1:
        np.testing.assert_array_equal(plan.routing, np.arange(N))
    else:
        np.testing.assert_array_equal(plan.routing, np.eye(N))
    assert plan.moves is None or not plan.moves.any()


@pytest.mark.parametrize(
    ("name", "move_parked"),
    [(name, False) for name in DECISIONS] + [(name, True) for name in DECISIONS_MOVING_PARKED],
)
def test_the_decisions_plan_is_the_hour_the_env_simulates(name, move_parked):
    mode = decision_mode(name)
    options = dict(decision=name, centralised=True, move_parked=move_parked, k=K)
    env, twin = fleet_v0.parallel_env(**options), fleet_v0.parallel_env(**options)
    env.reset(seed=3)
    twin.reset(seed=3)
    rng = np.random.default_rng(0)
    flow = mode.flow(twin.core.table, twin.core.scenario.distance_km)
    for _ in range(6):
        action = _random_action(mode, rng)
        *_, infos = env.step({"planner": action})
        core = twin.core
        joint = mode.planner_action(action, N, K)
        plan = mode.plan(
            core.sim, core.table, joint, core.mask(), move_parked=move_parked, flow=flow
        )
        metrics = core.sim.step(plan.routing, rebalance=plan.moves)
        assert plan.illegal == infos["planner"]["illegal_actions"]
        assert metrics == env.core.last_metrics
        np.testing.assert_array_equal(core.sim.parked_per_zone(), env.core.sim.parked_per_zone())
        # the twin's mask follows by the decision's parked rule
        core._mask = action_mask(core.sim, core.table, mode.parked_move(move_parked))
        np.testing.assert_array_equal(core._mask, env.core.mask())


@pytest.mark.parametrize("name", DECISIONS)
def test_agent_actions_give_the_zone_env_the_planners_joint_action(name):
    """What the trainer's zone view sends (`Decision.agent_actions`) is, zone by zone, the
    joint action the planner env takes from the same (n, ...) array."""
    mode = decision_mode(name)
    zones = fleet_v0.parallel_env(decision=name)
    planner = fleet_v0.parallel_env(decision=name, centralised=True)
    rng = np.random.default_rng(1)
    for _ in range(5):
        action = _random_action(mode, rng)
        if mode.discrete:
            action = np.clip(action, 0, K - 1)  # the learners' actions are valid indices
        per_agent = mode.agent_actions(zones.possible_agents, action)
        assert list(per_agent) == zones.possible_agents
        if mode.discrete:
            assert all(type(value) is int for value in per_agent.values())
        np.testing.assert_array_equal(
            zones._joint_actions(per_agent), planner._joint_actions({"planner": action})
        )


def test_the_stay_actions_are_the_tables():
    table = fleet_v0.parallel_env().core.table
    stay = stay_actions(table)
    np.testing.assert_array_equal(decision_mode("destination").stay_action(table), stay)
    weights = decision_mode("distribution").stay_action(table)
    np.testing.assert_array_equal(weights.argmax(axis=1), stay)
    np.testing.assert_array_equal(weights.sum(axis=1), np.ones(N))


# ---------------------------------------------------------------- no decision names outside
def decision_comparisons(source: str) -> list[tuple[int, list[str]]]:
    """(line, names) of every comparison in ``source`` against a decision name written out."""
    return name_comparisons(source, DECISIONS, "DECISIONS")


def test_the_scan_finds_every_form_of_comparison():
    source = """
if config.decision == "destination": pass
if "rebalance" != decision: pass
if decision in ("distribution", other): pass
width = 1 if self.decision == DECISIONS[2] else 4
match decision:
    case "rebalance": pass
if config.reward == "paper" and kind in ("nearest", "all"): pass
decision = "destination"
"""
    lines = [line for line, _ in decision_comparisons(source)]
    assert lines == [2, 3, 4, 5, 7]


def test_no_source_outside_decisions_compares_decision_names():
    found = name_comparisons_under(ROOT, DECISIONS, "DECISIONS", "savmarl/envs/decisions.py")
    excess = [
        f"{name}:{line}: compares against {names}; ask its Decision object"
        for name, hits in found.items()
        if hits
        for line, names in hits
    ]
    assert not excess, "\n".join(excess)
