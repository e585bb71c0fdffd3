"""RL4AMOD's equal-distribution baseline: equal shares asked, the env's flow carries them out."""

from __future__ import annotations

import numpy as np

from savmarl import fleet_v0
from savmarl.envs.core import ZONE_PREFIX
from savmarl.envs.planner import action_table
from savmarl.policies import POLICIES, PolicyContext, make_policy
from savmarl.policies.equal_distribution import EqualDistributionPolicy
from tests.cities import line_city


def line3(initial=(0, 0, 12)) -> PolicyContext:
    """Zones 0-1-2 on a line, no demand: only relocation moves vehicles."""
    scenario = line_city(spaces=(20, 20, 20), initial=initial, fees=(1.0, 1.0, 1.0))
    return PolicyContext(scenario, action_table(scenario, "all"))


def test_it_is_registered_as_a_fixed_rebalance_baseline():
    entry = POLICIES["equal_distribution"]
    assert not entry.trained and not entry.draws
    policy = make_policy("equal_distribution", line3())
    assert type(policy) is EqualDistributionPolicy and policy.decision == "rebalance"


def test_it_asks_for_the_same_share_everywhere_whatever_the_state():
    policy = make_policy("equal_distribution", line3())
    for info in ({}, {ZONE_PREFIX + "parked": np.array([9, 0, 3])}):
        assert np.array_equal(policy.act(None, None, info), np.full(3, 1 / 3, np.float32))


def test_the_env_evens_out_the_idle_fleet_in_one_step():
    # 12 idle vehicles all in zone 2 and no demand: one step leaves 4 in every zone
    context = line3()
    policy = make_policy("equal_distribution", context)
    env = fleet_v0.parallel_env(
        scenario=context.scenario, centralised=True, decision="rebalance", actions="all",
        mask_mode="info", episode_hours=3,
    )  # fmt: skip
    _, infos = env.reset(seed=0)
    assert infos["planner"][ZONE_PREFIX + "parked"].tolist() == [0, 0, 12]
    _, _, _, _, infos = env.step({"planner": policy.act(None, None, infos["planner"])})
    after = infos["planner"][ZONE_PREFIX + "parked"].tolist()
    assert after == [4, 4, 4]
    # already even: nothing moves the next step
    _, _, _, _, infos = env.step({"planner": policy.act(None, None, infos["planner"])})
    assert infos["planner"][ZONE_PREFIX + "parked"].tolist() == [4, 4, 4]
