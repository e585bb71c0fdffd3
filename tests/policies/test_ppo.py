"""PPO, its graph network and VDN: the pure functions by hand, configuration errors,
checkpoints that resume with identical numbers, and learning the known optimum of the one-way
city under each decision."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from savmarl import ConfigError
from savmarl.envs.core import EnvConfig
from savmarl.envs.planner import action_table
from savmarl.envs.rollout import run_policy
from savmarl.policies import PolicyContext, make_policy
from savmarl.policies.checkpoint import load_checkpoint
from savmarl.policies.config import LearnerConfig
from savmarl.policies.factory import make_learner
from savmarl.policies.graph import GraphActorCritic, node_features, zone_adjacency
from savmarl.policies.ppo import (
    INITIAL_SPREAD,
    categorical_entropy,
    categorical_log_prob,
    clipped_surrogate,
    dirichlet_entropy,
    dirichlet_log_prob,
    gae,
    logistic_normal_entropy,
    logistic_normal_log_prob,
    masked_softmax,
    sample_dirichlet,
    sample_logistic_normal,
)
from savmarl.policies.training import train
from savmarl.policies.vdn import joint_values, vdn_targets
from tests.cities import line_city
from tests.policies.resuming import whole_and_resumed
from tests.policies.test_learners import FixedDestinations, one_way_city


# ---------------------------------------------------------------- pure functions by hand
def test_gae_by_hand():
    rewards = np.array([1.0, 2.0, 3.0])
    values = np.array([0.5, 1.0, 1.5])
    next_values = np.array([1.0, 1.5, 2.0])
    ends = np.array([False, False, True])
    advantages, returns = gae(rewards, values, next_values, ends, gamma=0.5, lam=0.5)
    deltas = [1 + 0.5 * 1.0 - 0.5, 2 + 0.5 * 1.5 - 1.0, 3 + 0.5 * 2.0 - 1.5]  # 1.0, 1.75, 2.5
    a2 = deltas[2]
    a1 = deltas[1] + 0.25 * a2
    a0 = deltas[0] + 0.25 * a1
    assert advantages.tolist() == pytest.approx([a0, a1, a2])
    assert returns.tolist() == pytest.approx([a0 + 0.5, a1 + 1.0, a2 + 1.5])
    # an episode's end stops its advantages flowing back into the episode before
    cut, _ = gae(rewards, values, next_values, np.array([False, True, False]), 0.5, 0.5)
    assert cut.tolist() == pytest.approx([deltas[0] + 0.25 * deltas[1], deltas[1], deltas[2]])


def test_clipped_surrogate_by_hand():
    old = torch.log(torch.tensor([0.5, 0.5]))
    new = torch.log(torch.tensor([0.9, 0.1]))  # ratios 1.8 and 0.2
    advantages = torch.tensor([1.0, -1.0])
    # clipped at 1 + 0.2 for the positive advantage, at 1 - 0.2 for the negative one:
    # min(1.8, 1.2) * 1 = 1.2 and min(-0.2, -0.8) = -0.8
    loss = clipped_surrogate(new, old, advantages, 0.2)
    assert float(loss) == pytest.approx(-(1.2 - 0.8) / 2)


def test_masked_categorical_matches_torch_on_the_allowed_actions():
    logits = torch.tensor([[[0.3, -1.0, 2.0], [1.0, 0.0, 5.0]]])
    masks = torch.tensor([[[1, 1, 0], [1, 0, 1]]], dtype=torch.int8)
    actions = torch.tensor([[1, 2]])
    zone0 = torch.distributions.Categorical(logits=logits[0, 0, :2])
    zone1 = torch.distributions.Categorical(logits=logits[0, 1, [0, 2]])
    expected = zone0.log_prob(torch.tensor(1)) + zone1.log_prob(torch.tensor(1))
    assert float(categorical_log_prob(logits, masks, actions)) == pytest.approx(float(expected))
    entropy = float(zone0.entropy() + zone1.entropy())
    assert float(categorical_entropy(logits, masks)) == pytest.approx(entropy)
    # the gradient stays finite through the masked (-inf) entries
    logits.requires_grad_(True)
    categorical_entropy(logits, masks).sum().backward()
    assert torch.isfinite(logits.grad).all()


def test_masked_dirichlet_matches_torch_on_the_allowed_entries():
    alpha = torch.tensor([[[0.7, 2.0, 3.0], [1.5, 9.0, 0.4]]], dtype=torch.float64)
    masks = torch.tensor([[[1, 1, 1], [1, 0, 1]]], dtype=torch.int8)
    weights = torch.tensor([[[0.2, 0.3, 0.5], [0.6, 0.0, 0.4]]], dtype=torch.float64)
    full = torch.distributions.Dirichlet(alpha[0, 0])
    part = torch.distributions.Dirichlet(alpha[0, 1, [0, 2]])
    expected = full.log_prob(weights[0, 0]) + part.log_prob(weights[0, 1, [0, 2]])
    assert float(dirichlet_log_prob(alpha, masks, weights)) == pytest.approx(float(expected))
    entropy = float(full.entropy() + part.entropy())
    assert float(dirichlet_entropy(alpha, masks)) == pytest.approx(entropy)
    # a group with one allowed entry is certain: density 1, entropy 0
    single = torch.tensor([[[1, 0, 0]]], dtype=torch.int8)
    one = torch.tensor([[[1.0, 0.0, 0.0]]], dtype=torch.float64)
    assert float(dirichlet_log_prob(alpha[:, :1], single, one)) == pytest.approx(0.0)
    assert float(dirichlet_entropy(alpha[:, :1], single)) == pytest.approx(0.0)


def test_dirichlet_draws_sum_to_one_on_the_allowed_entries():
    masks = np.array([[1, 0, 1], [0, 1, 0]])
    draws = sample_dirichlet(np.full((2, 3), 0.1), masks, np.random.default_rng(0))
    assert draws.sum(axis=1).tolist() == pytest.approx([1.0, 1.0])
    assert (draws[masks == 0] == 0).all() and draws[1, 1] == 1.0


def _log_ratio_gaussian(means: torch.Tensor, std: float) -> torch.distributions.Distribution:
    """The Gaussian of ``log(w_i / w_K)`` when ``w = softmax(means + std * N(0, I))``."""
    size = len(means) - 1
    covariance = std**2 * (torch.eye(size, dtype=torch.float64) + 1.0)
    return torch.distributions.MultivariateNormal(means[:-1] - means[-1], covariance)


def test_masked_logistic_normal_matches_torch_on_the_log_ratios():
    means = torch.tensor([[[0.3, -1.0, 2.0], [1.0, 0.0, 5.0]]], dtype=torch.float64)
    masks = torch.tensor([[[1, 1, 1], [1, 0, 1]]], dtype=torch.int8)
    weights = torch.tensor([[[0.2, 0.3, 0.5], [0.6, 0.0, 0.4]]], dtype=torch.float64)
    std = 0.7
    log_std = torch.tensor(math.log(std))
    full = _log_ratio_gaussian(means[0, 0], std)
    part = _log_ratio_gaussian(means[0, 1, [0, 2]], std)
    ratios = [torch.log(w[:-1] / w[-1]) for w in (weights[0, 0], weights[0, 1, [0, 2]])]
    expected = full.log_prob(ratios[0]) + part.log_prob(ratios[1])
    log_prob = logistic_normal_log_prob(means, log_std, masks, weights)
    assert float(log_prob) == pytest.approx(float(expected))
    entropy = float(full.entropy() + part.entropy())
    assert float(logistic_normal_entropy(log_std, masks)) == pytest.approx(entropy)
    # whichever entry is the reference of the log-ratios, the density is the same
    first = _log_ratio_gaussian(means[0, 0].flip(0), std)
    flipped = first.log_prob(torch.log(weights[0, 0].flip(0)[:-1] / weights[0, 0, 0]))
    assert float(flipped) == pytest.approx(float(full.log_prob(ratios[0])))
    # a group with one allowed entry is certain: density 1, entropy 0
    single = torch.tensor([[[1, 0, 0]]], dtype=torch.int8)
    one = torch.tensor([[[1.0, 0.0, 0.0]]], dtype=torch.float64)
    assert float(logistic_normal_log_prob(means[:, :1], log_std, single, one)) == 0.0
    assert float(logistic_normal_entropy(log_std, single)) == 0.0
    # the spread's gradient is finite through the masked entries
    log_std.requires_grad_(True)
    logistic_normal_log_prob(means, log_std, masks, weights).backward()
    assert torch.isfinite(log_std.grad)


def test_logistic_normal_draws_are_softmaxes_of_the_drawn_logits():
    means = np.array([[0.5, 9.0, -1.0], [2.0, 0.0, 0.0]])
    masks = np.array([[1, 0, 1], [0, 1, 0]])
    draws = sample_logistic_normal(means, 0.3, masks, np.random.default_rng(0))
    noise = np.random.default_rng(0).standard_normal((2, 3))
    logits = means[0, [0, 2]] + 0.3 * noise[0, [0, 2]]
    assert draws[0, [0, 2]] == pytest.approx(np.exp(logits) / np.exp(logits).sum())
    assert (draws[masks == 0] == 0).all() and draws[1, 1] == 1.0
    # the mode: the means' softmax over the allowed entries
    mode = masked_softmax(means, masks)
    assert mode[0].tolist() == pytest.approx(
        [1 / (1 + math.exp(-1.5)), 0.0, 1 / (1 + math.exp(1.5))]
    )


def test_vdn_sums_the_zones_values_by_hand():
    q = torch.tensor([[[1.0, 4.0], [2.0, -1.0]]])  # (B=1, n=2, A=2)
    assert joint_values(q, torch.tensor([[1, 0]])).tolist() == [6.0]
    masks = torch.tensor([[[1, 0], [1, 1]]], dtype=torch.int8)  # zone 0 may only stay
    # 1 + 0.5 * (max allowed of zone 0 = 1, of zone 1 = 2)
    assert vdn_targets(torch.tensor([1.0]), q, masks, 0.5).tolist() == [2.5]


# ---------------------------------------------------------------- the graph network
def test_zone_adjacency_is_the_symmetric_normalised_nearest_zone_graph():
    city = line_city(spaces=(1, 1, 1, 1), initial=(1, 0, 0, 0), fees=(1.0,) * 4)
    adjacency = zone_adjacency(city, 1)
    edges = adjacency > 0
    # each zone to its nearest neighbour on the line, both ways, with self-loops
    assert edges.tolist() == [
        [True, True, False, False],
        [True, True, True, False],
        [False, True, True, True],
        [False, False, True, True],
    ]
    np.testing.assert_allclose(adjacency, adjacency.T)
    degree = edges.sum(axis=1)
    assert adjacency[0, 1] == pytest.approx(1 / math.sqrt(degree[0] * degree[1]))


def test_node_features_read_per_zone_blocks_then_globals():
    states = torch.tensor([[1.0, 2.0, 3.0, 10.0, 20.0, 30.0, 7.0]])  # 2 blocks of 3 zones, 1 global
    features = node_features(states, 3)
    assert features.tolist() == [[[1.0, 10.0, 7.0], [2.0, 20.0, 7.0], [3.0, 30.0, 7.0]]]


def test_messages_pass_only_along_edges():
    city = line_city(spaces=(1,) * 5, initial=(1, 0, 0, 0, 0), fees=(1.0,) * 5)
    network = GraphActorCritic(5, 10, 1, zone_adjacency(city, 1), hidden=(8, 8), layers=1)
    states = torch.rand(1, 10)
    before, _ = network(states)
    changed = states.clone()
    changed[0, 0] += 1.0  # zone 0's first feature
    after, _ = network(changed)
    moved = (before - after).abs().squeeze(2)[0] > 0
    # one convolution reaches zone 0's neighbour (zone 1) and no further
    assert moved.tolist() == [True, True, False, False, False]


# ---------------------------------------------------------------- configuration
@pytest.mark.parametrize(
    ("field", "value", "extra"),
    [
        ("ppo_epochs", 0, {}),
        ("minibatch_size", 1.5, {}),
        ("rollout_hours", -1, {}),
        ("clip_range", 0.0, {}),
        ("gae_lambda", 1.2, {}),
        ("entropy_coef", -0.1, {}),
        ("value_coef", float("nan"), {}),
        ("network", "transformer", {}),
        ("network", "graph", {"algorithm": "dqn"}),
        ("sharing", "independent", {"algorithm": "ppo", "network": "graph"}),
        ("graph_layers", 0, {}),
        ("graph_neighbours", 0, {}),
        ("simplex_head", "beta", {}),
    ],
)
def test_invalid_ppo_settings_are_config_errors(field, value, extra):
    with pytest.raises(ConfigError) as error:
        LearnerConfig(**{**extra, field: value})
    assert error.value.field == field


def test_the_logistic_normal_head_is_refused_where_the_head_is_a_categorical():
    config = LearnerConfig(
        algorithm="ppo", simplex_head="logistic_normal", weeks=1, episode_hours=2
    )
    with pytest.raises(ConfigError) as error:
        train(one_way_city(), config, env=EnvConfig(actions="all"))
    assert error.value.field == "simplex_head" and "'destination'" in str(error.value)


def test_the_other_learners_still_refuse_the_box_decisions():
    config = LearnerConfig(algorithm="dqn", weeks=1, episode_hours=2)
    with pytest.raises(ConfigError, match="is learnt by ppo"):
        train(one_way_city(), config, env=EnvConfig(actions="all", decision="rebalance"))


# ---------------------------------------------------------------- checkpoints
@pytest.mark.parametrize(
    ("algorithm", "decision", "options"),
    [
        ("ppo", "destination", {"sharing": "shared"}),
        ("ppo", "distribution", {}),
        ("ppo", "rebalance", {"network": "graph", "hidden": (16, 16)}),
        ("ppo", "distribution", {"sharing": "shared", "simplex_head": "logistic_normal"}),
        ("vdn", "destination", {"sharing": "independent", "learning_starts": 10}),
    ],
)
def test_an_interrupted_run_resumes_with_identical_numbers(tmp_path, algorithm, decision, options):
    scenario = one_way_city()
    env = EnvConfig(actions="all", decision=decision)
    config = LearnerConfig(
        algorithm=algorithm, weeks=4, episode_hours=12, rollout_hours=5, minibatch_size=4,
        ppo_epochs=2, **options,
    )  # fmt: skip
    whole, resumed = whole_and_resumed(tmp_path, scenario, config, env, 2)
    # repr: the records hold nan (epsilon), which equals nothing; repr shows floats exactly
    assert [repr(w) for w in resumed.weeks] == [repr(w) for w in whole.weeks]
    saved = [load_checkpoint(tmp_path / name)["learner"] for name in ("whole.pt", "cut.pt")]
    assert saved[0]["updates"] > 0
    for name, tensor in saved[0]["network"].items():
        assert torch.equal(tensor, saved[1]["network"][name]), name
    assert saved[0]["rng"] == saved[1]["rng"]


def test_a_ppo_checkpoint_resumes_only_its_own_decision(tmp_path):
    scenario = one_way_city()
    config = LearnerConfig(algorithm="ppo", weeks=1, episode_hours=4)
    checkpoint = tmp_path / "ppo.pt"
    train(
        scenario, config, env=EnvConfig(actions="all", decision="rebalance"), checkpoint=checkpoint
    )
    with pytest.raises(ConfigError, match="decision"):
        train(scenario, config, env=EnvConfig(actions="all"), checkpoint=checkpoint)
    table = action_table(scenario, "all")
    policy = make_policy("ppo", PolicyContext(scenario, table, str(checkpoint)))
    assert policy.decision == "rebalance"  # the rollout runs it on the decision it learnt
    shares = policy.act(np.zeros(6, np.float32), np.ones((2, 2), np.int8), {})
    assert shares.shape == (2,) and shares.sum() == pytest.approx(1.0)
    with pytest.raises(ConfigError, match="a ppo checkpoint, not dqn"):
        dqn = tmp_path / "dqn.pt"
        train(scenario, LearnerConfig(weeks=1, episode_hours=2), env=EnvConfig(actions="all"),
              checkpoint=dqn)  # fmt: skip
        make_policy("ppo", PolicyContext(scenario, table, str(dqn)))


@pytest.mark.parametrize("decision", ["destination", "distribution"])
@pytest.mark.parametrize("sharing", ["centralised", "shared", "independent"])
def test_ppo_starts_from_stay_and_its_checkpoint_keeps_the_start(tmp_path, decision, sharing):
    scenario = line_city(spaces=(5, 5, 5), initial=(2, 2, 2), fees=(1.0, 1.0, 1.0))
    table = action_table(scenario, "all")  # zone z stays by action z, not 0
    config = LearnerConfig(algorithm="ppo", sharing=sharing, weeks=1, episode_hours=1)
    checkpoint = tmp_path / "ppo.pt"
    train(scenario, config, env=EnvConfig(actions="all", decision=decision), checkpoint=checkpoint)
    policy = make_policy("ppo", PolicyContext(scenario, table, str(checkpoint)))
    action = policy.act(np.zeros(9, np.float32), np.ones((3, 3), np.int8), {})
    if decision == "destination":
        assert list(action) == [0, 1, 2]
    else:  # one short update barely moves the 0.9 of each zone's weight on its own zone
        assert np.diag(action) == pytest.approx([0.9] * 3, abs=0.02)
    fresh = make_policy("ppo", PolicyContext(scenario, table, str(checkpoint)))
    unbiased = LearnerConfig(algorithm="ppo", start_from_stay=False)

    uniform = make_learner(3, 3, unbiased, 9, np.arange(3), decision=decision)
    assert np.array_equal(fresh.act(np.zeros(9, np.float32), np.ones((3, 3), np.int8), {}), action)
    if decision == "distribution":
        weights = uniform.greedy(np.zeros(9, np.float32), np.ones((3, 3), np.int8))
        assert weights == pytest.approx(np.full((3, 3), 1 / 3), abs=0.01)


def test_the_logistic_normal_head_starts_from_stay_and_leaves_old_run_ids_alone(tmp_path):
    scenario = line_city(spaces=(5, 5, 5), initial=(2, 2, 2), fees=(1.0, 1.0, 1.0))
    table = action_table(scenario, "all")  # zone z stays by action z
    config = LearnerConfig(
        algorithm="ppo", sharing="shared", simplex_head="logistic_normal", weeks=1,
        episode_hours=1,
    )  # fmt: skip
    checkpoint = tmp_path / "ppo.pt"
    env = EnvConfig(actions="all", decision="distribution")
    train(scenario, config, env=env, checkpoint=checkpoint)
    policy = make_policy("ppo", PolicyContext(scenario, table, str(checkpoint)))
    # the spread is an actor weight of the network, saved and restored with it
    log_std = policy.learner.network.state_dict()["log_std"]
    assert float(log_std) == pytest.approx(math.log(INITIAL_SPREAD), abs=0.05)
    action = policy.act(np.zeros(9, np.float32), np.ones((3, 3), np.int8), {})
    assert np.diag(action) == pytest.approx([0.9] * 3, abs=0.02)  # the mode of the prior
    fresh = make_learner(3, 3, config, 9, np.arange(3), decision="distribution")
    assert float(fresh.network.log_std) == math.log(INITIAL_SPREAD)
    assert any(p is fresh.network.log_std for p in fresh.actor_parameters)
    assert "log_std" not in make_learner(3, 3, LearnerConfig(algorithm="ppo"), 9,
                                         decision="distribution").network.state_dict()  # fmt: skip
    # a run of the Dirichlet (the default) writes its config as before the head's choice came
    assert "simplex_head" not in LearnerConfig().as_dict()
    assert LearnerConfig.from_dict(config.as_dict()) == config
    assert LearnerConfig.from_dict(LearnerConfig().as_dict()) == LearnerConfig()


# ---------------------------------------------------------------- learning the one-way city
class Fixed:
    """A fixed action under a given decision."""

    def __init__(self, action, decision: str) -> None:
        self.action, self.decision = np.asarray(action, dtype=float), decision

    def reset(self, seed=None) -> None:
        pass

    def act(self, observation, mask, info) -> np.ndarray:
        return self.action


class Sampling:
    """A learner's own stochastic policy (its ``act``), seeded per episode."""

    def __init__(self, learner) -> None:
        self.learner, self.decision = learner, learner.decision

    def reset(self, seed=None) -> None:
        self.learner.rng = np.random.default_rng(seed)

    def act(self, observation, mask, info) -> np.ndarray:
        return self.learner.act(observation, mask)


def weekly(policy, scenario) -> float:
    """Mean weekly reward over three seeds, "all zones" actions."""
    runs = [run_policy(scenario, policy, weeks=1, seed=s, actions="all") for s in range(3)]
    return float(np.mean([r.weekly_rewards[0] for r in runs]))


# decision -> (the optimum, what an untrained policy does on average: uniform choices)
REFERENCES = {
    "destination": (FixedDestinations([1, 1]), "random"),
    "distribution": (
        Fixed([[0, 1], [0, 1]], "distribution"),
        Fixed([[0.5] * 2] * 2, "distribution"),
    ),
    "rebalance": (Fixed([0, 1], "rebalance"), Fixed([0.5, 0.5], "rebalance")),
}
# steps of 1e-2 made the Dirichlets unstable. The Dirichlets learn from uniform, as the test
# measures: from the stay prior (0.9 of each zone's weight on staying, the worst choice here)
# 100 weeks reached -1,106 against uniform's -1,014 and the optimum's -817
DIRICHLET = {"learning_rate": 1e-3, "start_from_stay": False}
# the logistic normal at the test's 3e-3, from uniform too; where the Dirichlet fell short of
# the bar (docs/learners.md): shared zones under "distribution", the graph under "rebalance".
# The shared zones take 4 passes over each day's rollout: with 10 they reached the optimum at
# seeds 0 and 2 but 54% at seed 1; with 4, 93% or more at seeds 0-2 (the Dirichlet: 71%)
LOGISTIC = {"simplex_head": "logistic_normal", "start_from_stay": False}
PPO_CASES = [
    ("destination", {"sharing": "centralised"}, 40),
    ("destination", {"sharing": "shared"}, 40),
    ("distribution", {"sharing": "centralised", **DIRICHLET}, 100),
    ("distribution", {"sharing": "shared", "ppo_epochs": 4, **LOGISTIC}, 100),
    ("rebalance", {"sharing": "centralised", **DIRICHLET}, 100),
    ("rebalance", {"sharing": "shared", **DIRICHLET}, 100),
    ("rebalance", {"network": "graph", "hidden": (32, 32), **LOGISTIC}, 100),
]


def _learnt(tmp_path, algorithm: str, decision: str, options: dict, weeks: int):
    scenario = one_way_city()
    table = action_table(scenario, "all")
    references = [
        make_policy(p, PolicyContext(scenario, table)) if isinstance(p, str) else p
        for p in REFERENCES[decision]
    ]
    optimal, uniform = (weekly(policy, scenario) for policy in references)
    assert optimal > uniform  # the city is what its docstring says, under every decision
    config = LearnerConfig(
        algorithm=algorithm, episode_hours=24, weeks=weeks, rollout_hours=24,
        learning_rate=options.pop("learning_rate", 3e-3), **options,
    )  # fmt: skip
    checkpoint = tmp_path / "checkpoint.pt"
    train(scenario, config, env=EnvConfig(actions="all", decision=decision), checkpoint=checkpoint)
    policy = make_policy(algorithm, PolicyContext(scenario, table, str(checkpoint)))
    return scenario, policy, optimal, uniform


@pytest.mark.slow
@pytest.mark.parametrize(("decision", "options", "weeks"), PPO_CASES)
def test_ppo_finds_the_one_way_citys_optimum(tmp_path, decision, options, weeks):
    scenario, policy, optimal, uniform = _learnt(tmp_path, "ppo", decision, dict(options), weeks)
    # the mode and the sampled policy both get at least 80% of the way from uniform to optimal
    for learnt in (weekly(policy, scenario), weekly(Sampling(policy.learner), scenario)):
        assert learnt >= uniform + 0.8 * (optimal - uniform), (learnt, uniform, optimal)


def test_ppo_planner_finds_the_one_way_citys_optimum_quickly(tmp_path):
    """The fast check of the default suite; every decision and sharing is in the slow test."""
    scenario, policy, optimal, uniform = _learnt(tmp_path, "ppo", "destination", {}, 30)
    for learnt in (weekly(policy, scenario), weekly(Sampling(policy.learner), scenario)):
        assert learnt >= uniform + 0.8 * (optimal - uniform), (learnt, uniform, optimal)


@pytest.mark.parametrize("sharing", ["shared", pytest.param("independent", marks=pytest.mark.slow)])
def test_vdn_finds_the_one_way_citys_optimum(tmp_path, sharing):
    options = dict(
        sharing=sharing, learning_starts=100, target_update_every=100, epsilon_fraction=0.5,
        buffer_size=5_000, learning_rate=1e-3,
    )  # fmt: skip
    scenario, policy, optimal, uniform = _learnt(tmp_path, "vdn", "destination", options, 40)
    learnt = weekly(policy, scenario)
    assert learnt >= uniform + 0.8 * (optimal - uniform), (learnt, uniform, optimal)
