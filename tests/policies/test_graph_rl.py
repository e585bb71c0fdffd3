"""A2C and SAC over the idle fleet's desired Dirichlet: the allowed-move graph and its edge
features, the network's shapes and the shared view's locality, the losses by hand,
configuration errors, checkpoints that resume with identical numbers, the command's defaults,
and learning the one-way city's optimum."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from savmarl import ConfigError
from savmarl.envs.core import EnvConfig
from savmarl.envs.planner import action_table
from savmarl.policies import PolicyContext, make_policy
from savmarl.policies.a2c import A2CLearner, a2c_loss
from savmarl.policies.checkpoint import load_checkpoint
from savmarl.policies.config import LearnerConfig
from savmarl.policies.factory import make_learner
from savmarl.policies.graph_rl import (
    GraphActor,
    GraphCritic,
    edge_features,
    graph_tensors,
    mean_matrix,
    move_graph,
)
from savmarl.policies.sac import (
    SACLearner,
    actor_loss,
    critic_loss,
    soft_targets,
    temperature_loss,
)
from savmarl.policies.training import train
from tests.cities import line_city
from tests.policies.resuming import whole_and_resumed
from tests.policies.test_learners import one_way_city
from tests.policies.test_ppo import REFERENCES, Sampling, weekly

REBALANCE = EnvConfig(actions="all", decision="rebalance")


def _line(n: int = 5):
    return line_city(spaces=(2,) * n, initial=(1,) + (0,) * (n - 1), fees=(1.0,) * n)


# ---------------------------------------------------------------- the graph
def test_the_move_graph_is_the_action_table_s_moves_both_ways():
    table = np.array([[0, 1], [1, 0], [2, 1], [3, 2]])  # zone 2 may send to 1, not 1 to 2
    senders, receivers = move_graph(table)
    assert sorted(zip(senders.tolist(), receivers.tolist(), strict=True)) == [
        (0, 1), (1, 0), (1, 2), (2, 1), (2, 3), (3, 2)
    ]  # fmt: skip
    # ordered by receiver; the mean over a zone's incoming edges
    assert receivers.tolist() == sorted(receivers.tolist())
    average = mean_matrix(4, receivers)
    assert average.sum(axis=1).tolist() == pytest.approx([1.0] * 4)
    assert average[1, receivers == 1].tolist() == [0.5, 0.5]
    # a zone that may send nowhere and that nobody sends to has no neighbours
    lonely = move_graph(np.array([[0], [1]]))
    assert [len(side) for side in lonely] == [0, 0]
    assert mean_matrix(2, lonely[1]).shape == (2, 0)


def test_edge_features_are_travel_time_and_distance_over_their_largest_values():
    city = _line(3)  # 10 min and 5 km a step on the line; the longest pair is 20 min, 10 km
    senders, receivers, edges = graph_tensors(city, 2)
    pairs = list(zip(senders.tolist(), receivers.tolist(), strict=True))
    assert sorted(pairs) == [(0, 1), (1, 0), (1, 2), (2, 1)]
    assert edges.shape == (4, 2) and edges.dtype == np.float32
    np.testing.assert_allclose(edges, [[0.5, 0.5]] * 4)
    far = edge_features(city, np.array([0]), np.array([2]))
    np.testing.assert_allclose(far, [[1.0, 1.0]])


# ---------------------------------------------------------------- the network
@pytest.mark.parametrize("sharing", ["centralised", "shared"])
def test_the_networks_shapes(sharing):
    city = _line(4)
    graph = graph_tensors(city, 2)
    states = torch.rand(3, 6 * 4 + 5)  # the extended observation: 6 blocks and the clock
    actor = GraphActor(4, 29, graph, sharing, (8, 8), 2)
    assert actor(states).shape == (3, 4)
    assert GraphCritic(4, 29, graph, (8, 8), 2)(states).shape == (3,)
    q = GraphCritic(4, 29, graph, (8, 8), 2, action_input=True)
    shares = torch.full((3, 4), 0.25)
    assert q(states, shares).shape == (3,)
    assert not torch.equal(q(states, shares), q(states, torch.tensor([[1.0, 0, 0, 0]] * 3)))


def _moved_by_zone_4(sharing: str, layers: int) -> list[bool]:
    """Which zones' outputs change when zone 4 (the end of the line) changes its features."""
    city = _line(5)
    torch.manual_seed(0)
    actor = GraphActor(5, 15, graph_tensors(city, 2), sharing, (8, 8), layers)
    states = torch.rand(1, 15)
    changed = states.clone()
    changed[0, 4] += 1.0  # zone 4's first feature (the blocks are feature by feature)
    changed[0, 9] -= 0.5  # and its second
    return ((actor(states) - actor(changed)).abs() > 0)[0].tolist()


def test_the_shared_view_is_local_and_the_centralised_view_global():
    # the chain 0 - 1 - 2 - 3 - 4: each round of messages reaches one zone further
    assert _moved_by_zone_4("shared", 1) == [False, False, False, True, True]
    assert _moved_by_zone_4("shared", 2) == [False, False, True, True, True]
    # the global readout carries zone 4's features to every zone
    assert _moved_by_zone_4("centralised", 1) == [True] * 5


def test_messages_carry_the_edge_features():
    city = _line(3)
    senders, receivers, edges = graph_tensors(city, 2)
    torch.manual_seed(0)
    actor = GraphActor(3, 9, (senders, receivers, edges), "shared", (8, 8), 1)
    states = torch.rand(2, 9)
    before = actor(states)
    actor.edges.mul_(2.0)
    assert not torch.allclose(before, actor(states))


# ---------------------------------------------------------------- the losses by hand
def test_sac_losses_by_hand():
    rewards = torch.tensor([1.0, -2.0])
    q1n, q2n = torch.tensor([3.0, 5.0]), torch.tensor([4.0, 1.0])
    log_probs = torch.tensor([0.5, -1.0])
    # r + 0.9 (min(Q1', Q2') - 0.2 log pi): 1 + 0.9 (3 - 0.1) and -2 + 0.9 (1 + 0.2)
    targets = soft_targets(rewards, q1n, q2n, log_probs, 0.2, 0.9)
    assert targets.tolist() == pytest.approx([1 + 0.9 * 2.9, -2 + 0.9 * 1.2])
    q1, q2 = torch.tensor([0.0, 1.0]), torch.tensor([2.0, 2.0])
    assert float(critic_loss(q1, q2, torch.tensor([1.0, 1.0]))) == pytest.approx(0.5 + 1.0)
    # mean(0.2 log pi - min(Q1, Q2)) = mean(0.1 - 0, -0.2 - 1)
    assert float(actor_loss(log_probs, q1, q2, 0.2)) == pytest.approx((0.1 - 1.2) / 2)
    # -mean(log alpha (log pi + H)): log alpha 0.5, H = -1: -(0.5 (-0.5) + 0.5 (-2)) / 2
    log_alpha = torch.tensor(0.5, requires_grad=True)
    loss = temperature_loss(log_alpha, log_probs, -1.0)
    assert float(loss.detach()) == pytest.approx(-(0.5 * -0.5 + 0.5 * -2.0) / 2)
    loss.backward()  # entropy (-mean log pi = 0.25) above the target -1: alpha shrinks
    assert float(log_alpha.grad) == pytest.approx(1.25) and log_alpha.grad > 0


def test_a2c_loss_by_hand():
    log_probs = torch.tensor([-1.0, -2.0])
    entropies = torch.tensor([0.5, 1.5])
    values, returns = torch.tensor([1.0, 2.0]), torch.tensor([2.0, 0.0])
    advantages = torch.tensor([3.0, 1.0])  # standardised: +-1 / sqrt(2)
    a = 1 / math.sqrt(2)
    expected = -(-1.0 * a + -2.0 * -a) / 2 + 0.5 * (1.0 + 4.0) / 2 - 0.01 * 1.0
    loss = a2c_loss(log_probs, entropies, values, advantages, returns, 0.5, 0.01)
    assert float(loss) == pytest.approx(expected)
    # one step: no standardisation
    single = a2c_loss(log_probs[:1], entropies[:1], values[:1], advantages[:1], returns[:1],
                      0.5, 0.0)  # fmt: skip
    assert float(single) == pytest.approx(3.0 + 0.5)


def _learner(algorithm: str, **options) -> SACLearner | A2CLearner:
    config = LearnerConfig(algorithm=algorithm, network="graph", hidden=(8, 8), **options)
    scenario = one_way_city()
    return make_learner(2, 2, config, 6, decision="rebalance", scenario=scenario)


def test_the_temperature_follows_the_entropy_against_its_target():
    state = np.full(6, 0.5, np.float32)
    mask = np.ones((2, 2), np.int8)
    # far below the entropy; at the uniform Dirichlet's, the most there is (Beta(2, 2) at the
    # start has less)
    for target, direction in ((-20.0, -1.0), (0.0, 1.0)):
        learner = _learner("sac", learning_starts=4, batch_size=4, target_entropy=target)
        start = learner.alpha
        for _ in range(6):
            learner.observe(state, mask, learner.act(state, mask), 1.0, state, mask, False)
        assert learner.updates == 3
        assert math.copysign(1.0, learner.alpha - start) == direction
    fixed = _learner("sac", learning_starts=1, batch_size=2, learn_alpha=False, initial_alpha=0.3)
    for _ in range(3):
        fixed.observe(state, mask, fixed.act(state, mask), 1.0, state, mask, False)
    assert fixed.updates == 3 and fixed.alpha == pytest.approx(0.3)


def test_an_update_leaves_torch_s_global_generator_alone_and_moves_the_targets():
    learner = _learner("sac", learning_starts=1, batch_size=2, tau=0.25)
    state, mask = np.full(6, 0.5, np.float32), np.ones((2, 2), np.int8)
    torch.manual_seed(123)
    before = torch.get_rng_state()
    target = [p.clone() for p in learner.targets.parameters()]
    learner.observe(state, mask, learner.act(state, mask), 1.0, state, mask, False)
    assert torch.equal(torch.get_rng_state(), before)
    online = list(learner.critics.parameters())
    moved = list(learner.targets.parameters())
    # Polyak: a quarter of the way from the old target to the updated critic
    for old, new, critic in zip(target, moved, online, strict=True):
        torch.testing.assert_close(new, 0.75 * old + 0.25 * critic)


def test_greedy_is_the_dirichlet_mean_and_act_draws_from_the_learner_s_generator():
    learner = _learner("a2c")
    state, mask = np.random.default_rng(0).random(6).astype(np.float32), np.ones((2, 2), np.int8)
    with torch.no_grad():
        alpha = learner.alphas(torch.as_tensor(state[None]))[0].numpy()
    np.testing.assert_allclose(learner.greedy(state, mask), alpha / alpha.sum())
    again = _learner("a2c")
    drawn = [learner.act(state, mask) for _ in range(3)]
    assert [a.sum() for a in drawn] == pytest.approx([1.0] * 3)
    np.testing.assert_array_equal(
        np.stack(drawn), np.stack([again.act(state, mask) for _ in range(3)])
    )


def test_a2c_s_logistic_normal_head_learns_its_spread_and_keeps_it_in_the_checkpoint():
    learner = _learner("a2c", simplex_head="logistic_normal", rollout_hours=2)
    state, mask = np.random.default_rng(1).random(6).astype(np.float32), np.ones((2, 2), np.int8)
    with torch.no_grad():
        means = learner.network(torch.as_tensor(state[None]))[0].double().numpy()
    greedy = learner.greedy(state, mask)
    np.testing.assert_allclose(greedy, np.exp(means) / np.exp(means).sum())
    drawn = learner.act(state, mask)
    assert drawn.sum() == pytest.approx(1.0) and not np.allclose(drawn, greedy)
    spread = float(learner.network.log_std)
    for _ in range(2):  # one rollout of two steps: one update
        learner.observe(state, mask, learner.act(state, mask), 1.0, state, mask, False)
    assert float(learner.network.log_std) != spread
    saved = learner.state_dict()
    again = _learner("a2c", simplex_head="logistic_normal", rollout_hours=2)
    again.load_state_dict(saved)
    assert float(again.network.log_std) == float(learner.network.log_std)
    with pytest.raises(RuntimeError, match="log_std"):
        _learner("a2c").load_state_dict(saved)  # a Dirichlet actor has no spread


# ---------------------------------------------------------------- configuration
@pytest.mark.parametrize(
    ("field", "value", "extra"),
    [
        ("tau", 0.0, {}),
        ("tau", 1.5, {}),
        ("initial_alpha", 0.0, {}),
        ("learn_alpha", 1, {}),
        ("target_entropy", float("nan"), {}),
        ("critic_learning_rate", -1e-3, {}),
        ("network", "mlp", {"algorithm": "sac"}),
        ("network", "mlp", {"algorithm": "a2c"}),
        ("sharing", "independent", {"algorithm": "sac", "network": "graph"}),
    ],
)
def test_invalid_settings_are_config_errors(field, value, extra):
    with pytest.raises(ConfigError) as error:
        LearnerConfig(**{**extra, field: value})
    assert error.value.field == field


def test_the_new_fields_keep_old_run_ids():
    assert not {"tau", "initial_alpha", "learn_alpha", "target_entropy",
                "critic_learning_rate"} & set(LearnerConfig().as_dict())  # fmt: skip
    changed = LearnerConfig(algorithm="sac", network="graph", tau=0.01).as_dict()
    assert changed["tau"] == 0.01 and LearnerConfig.from_dict(changed).tau == 0.01


@pytest.mark.parametrize("algorithm", ["a2c", "sac"])
def test_they_learn_the_rebalance_decision_only(algorithm):
    config = LearnerConfig(algorithm=algorithm, network="graph", weeks=1, episode_hours=2)
    with pytest.raises(ConfigError, match="decision: got 'destination'"):
        train(one_way_city(), config, env=EnvConfig(actions="all"))


@pytest.mark.parametrize("algorithm", ["a2c", "sac"])
def test_the_command_picks_their_only_decision_and_network(algorithm):
    from savmarl.cli import build_parser
    from savmarl.cli.train import resolve_run
    from savmarl.policies.settings import LEARNING_ENV
    from tests.cli.test_cli_steps import tiny3_with_fares

    parser = build_parser()
    args = parser.parse_args(["train", algorithm, "--protocol", "rl4amod", "--out", "o"])
    config, env = resolve_run(args, LEARNING_ENV, tiny3_with_fares())
    assert (config.network, env.decision, env.reward) == ("graph", "rebalance", "profit")
    args = parser.parse_args(["train", algorithm, "--network", "mlp", "--out", "o"])
    with pytest.raises(ConfigError, match="network: got 'mlp'"):
        resolve_run(args, LEARNING_ENV, tiny3_with_fares())
    # where an algorithm has several choices, nothing is picked for it
    config, env = resolve_run(parser.parse_args(["train", "ppo", "--out", "o"]), LEARNING_ENV)
    assert (config.network, env.decision) == ("mlp", "destination")


# ---------------------------------------------------------------- checkpoints
@pytest.mark.parametrize(
    ("algorithm", "options"),
    [
        ("sac", {"learning_starts": 5, "batch_size": 8, "buffer_size": 30}),
        ("a2c", {"sharing": "shared", "rollout_hours": 5}),
    ],
)
def test_an_interrupted_run_resumes_with_identical_numbers(tmp_path, algorithm, options):
    scenario = one_way_city()
    config = LearnerConfig(
        algorithm=algorithm, network="graph", weeks=4, episode_hours=12, hidden=(8, 8),
        eval_every=2, eval_weeks=1, **options,
    )  # fmt: skip
    whole, resumed = whole_and_resumed(tmp_path, scenario, config, REBALANCE, 2)
    assert [repr(w) for w in resumed.weeks] == [repr(w) for w in whole.weeks]
    assert [repr(e) for e in resumed.evaluations] == [repr(e) for e in whole.evaluations]
    saved = [load_checkpoint(tmp_path / name)["learner"] for name in ("whole.pt", "cut.pt")]
    assert saved[0]["updates"] > 0
    for key in ("network", "critics", "target", "value"):
        for name, tensor in saved[0].get(key, {}).items():
            assert torch.equal(tensor, saved[1][key][name]), (key, name)
    assert saved[0]["rng"] == saved[1]["rng"]
    if algorithm == "sac":
        assert torch.equal(saved[0]["draws"], saved[1]["draws"])
        assert torch.equal(saved[0]["log_alpha"], saved[1]["log_alpha"])
        assert torch.equal(saved[0]["replay"]["shares"], saved[1]["replay"]["shares"])
    # the trained policy plays the checkpoint under the decision it learnt
    table = action_table(scenario, "all")
    policy = make_policy(algorithm, PolicyContext(scenario, table, str(tmp_path / "cut.pt")))
    assert policy.decision == "rebalance"
    assert policy.act(np.zeros(6, np.float32), np.ones((2, 2), np.int8), {}).sum() == (
        pytest.approx(1.0)
    )


def test_a_damaged_sac_state_is_refused(tmp_path):
    learner = _learner("sac")
    state = learner.state_dict()
    state["replay"] = {**state["replay"], "size": 3}  # the arrays hold none
    with pytest.raises(ValueError, match="replay buffer states of shape"):
        _learner("sac").load_state_dict(state)
    state = learner.state_dict()
    state["log_alpha"] = torch.tensor(float("nan"), dtype=torch.float64)
    with pytest.raises(ValueError, match="log_alpha"):
        _learner("sac").load_state_dict(state)


# ---------------------------------------------------------------- learning the one-way city
def _learnt(tmp_path, algorithm: str, weeks: int, options: dict):
    scenario = one_way_city()
    table = action_table(scenario, "all")
    optimal, uniform = (weekly(policy, scenario) for policy in REFERENCES["rebalance"])
    assert optimal > uniform
    config = LearnerConfig(
        algorithm=algorithm, network="graph", episode_hours=24, weeks=weeks, hidden=(32, 32),
        **options,
    )  # fmt: skip
    checkpoint = tmp_path / "checkpoint.pt"
    train(scenario, config, env=REBALANCE, checkpoint=checkpoint)
    policy = make_policy(algorithm, PolicyContext(scenario, table, str(checkpoint)))
    return scenario, policy, optimal, uniform


def _check_learnt(scenario, policy, optimal, uniform, sampled: bool = True) -> None:
    # the mean (and the sampled policy) get at least 80% of the way from uniform; SAC's
    # sampled policy keeps its target entropy by design, so only its mean is held to it
    played = [policy] + ([Sampling(policy.learner)] if sampled else [])
    for learnt in (weekly(p, scenario) for p in played):
        assert learnt >= uniform + 0.8 * (optimal - uniform), (learnt, uniform, optimal)


def test_sac_finds_the_one_way_citys_optimum_quickly(tmp_path):
    """The fast check of the default suite; the other cases are in the slow tests."""
    _check_learnt(*_learnt(tmp_path, "sac", 12, {"learning_starts": 100}), sampled=False)


LOGISTIC = {"simplex_head": "logistic_normal"}
A2C_SHORTFALL = pytest.mark.xfail(
    reason="known shortfall (docs/learners.md): A2C's mean stops about half of the way from "
    "uniform (2 of the 3 vehicles uphill) in 100-300 weeks",
    strict=False,
)


@pytest.mark.slow
@pytest.mark.parametrize(
    ("algorithm", "weeks", "options"),
    [
        ("sac", 20, {"sharing": "shared", "learning_starts": 100}),
        pytest.param("a2c", 100, {"rollout_hours": 4, "learning_rate": 3e-3}, marks=A2C_SHORTFALL),
        pytest.param(
            "a2c",
            100,
            {"sharing": "shared", "rollout_hours": 4, "learning_rate": 3e-3},
            marks=A2C_SHORTFALL,
        ),
        ("a2c", 100, {"rollout_hours": 4, "learning_rate": 3e-3, **LOGISTIC}),
        ("a2c", 100, {"sharing": "shared", "rollout_hours": 4, "learning_rate": 3e-3, **LOGISTIC}),
    ],
)
def test_they_find_the_one_way_citys_optimum(tmp_path, algorithm, weeks, options):
    _check_learnt(*_learnt(tmp_path, algorithm, weeks, dict(options)), sampled=algorithm == "a2c")
