"""Evaluation as a paper does it: the greedy policy on fixed weeks that training never sees."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from savmarl.envs.parallel import FleetPlannerParallelEnv
from savmarl.envs.planner import action_table
from savmarl.envs.rollout import play_episode, policy_env_config
from savmarl.policies import PolicyContext, make_policy
from savmarl.policies.config import LearnerConfig
from savmarl.policies.settings import LEARNING_ENV
from savmarl.policies.training import (
    EVAL_SEED_OFFSET,
    _PlannerView,
    evaluation_seed,
    load_checkpoint,
    train,
    week_seed,
)
from savmarl.sim import summarize
from tests.policies.test_learners import one_way_city

ENV = LEARNING_ENV.replace(actions="all")
SMALL = dict(episode_hours=24, learning_starts=20, target_update_every=20, buffer_size=500)


def seeds_used(monkeypatch, scenario, config) -> list[int]:
    used: list[int] = []
    reset = _PlannerView.reset

    def spy(self, seed):
        used.append(seed)
        return reset(self, seed)

    monkeypatch.setattr(_PlannerView, "reset", spy)
    train(scenario, config, env=ENV)
    monkeypatch.undo()
    return used


def test_evaluation_weeks_never_overlap_training_weeks(monkeypatch):
    scenario = one_way_city()
    runs = {}
    for algorithm, seed in (("dqn", 0), ("reinforce", 7)):
        config = LearnerConfig(
            algorithm=algorithm, seed=seed, weeks=4, eval_every=2, eval_weeks=3, **SMALL
        )
        used = seeds_used(monkeypatch, scenario, config)
        training = [week_seed(seed, w) for w in range(4)]
        evaluation = [evaluation_seed(i) for i in range(3)]
        # week 1, week 2, evaluation, week 3, week 4, evaluation
        assert used == training[:2] + evaluation + training[2:] + evaluation
        runs[algorithm] = set(used) - set(training)
    # every method, whatever its seed, is evaluated on the same weeks
    assert runs["dqn"] == runs["reinforce"] == {evaluation_seed(i) for i in range(3)}
    # by construction: every training seed is a 32-bit value, every evaluation seed is above
    many = {week_seed(s, w) for s in range(50) for w in range(500)}
    assert max(many) < EVAL_SEED_OFFSET <= min(evaluation_seed(i) for i in range(1000))


def test_evaluating_changes_nothing_in_training():
    scenario = one_way_city()
    quiet = train(scenario, LearnerConfig(weeks=3, eval_weeks=0, **SMALL), env=ENV)
    watched = train(scenario, LearnerConfig(weeks=3, eval_every=1, eval_weeks=2, **SMALL), env=ENV)
    assert quiet.weeks == watched.weeks and quiet.evaluations == []
    assert [r.after_week for r in watched.evaluations] == [1, 1, 2, 2, 3, 3]
    assert [r.eval_week for r in watched.evaluations] == [0, 1] * 3


def test_evaluation_every_k_weeks_and_after_the_last():
    scenario = one_way_city()
    result = train(scenario, LearnerConfig(weeks=5, eval_every=2, eval_weeks=1, **SMALL), env=ENV)
    assert [r.after_week for r in result.evaluations] == [2, 4, 5]
    assert result.final_evaluation() == [result.evaluations[-1]]


@pytest.mark.parametrize("algorithm", ["dqn", "reinforce"])
def test_the_recorded_evaluation_is_the_trained_policys_on_the_evaluation_week(algorithm, tmp_path):
    """The checkpoint's evaluation row equals a rollout of the saved greedy (or mode) policy
    on the evaluation week's seed, in the observation it learnt on."""
    scenario = one_way_city()
    checkpoint = tmp_path / "run.pt"
    config = LearnerConfig(algorithm=algorithm, weeks=3, eval_weeks=1, **SMALL)
    result = train(scenario, config, env=ENV, checkpoint=checkpoint)
    saved = load_checkpoint(checkpoint)
    assert saved["evaluations"] == [dataclasses.asdict(r) for r in result.evaluations]
    assert saved["observation"] == "extended"
    policy = make_policy(
        algorithm, PolicyContext(scenario, action_table(scenario, "all"), checkpoint)
    )
    env_config = policy_env_config(policy, ENV, 24)
    assert env_config.observation == "extended"
    episode = play_episode(
        FleetPlannerParallelEnv(scenario, env_config), policy, evaluation_seed(0), 0
    )
    summary = summarize(episode.hours, scenario.fleet_size)
    final = result.final_evaluation()[0]
    assert final.total_cost == pytest.approx(summary.total_cost, rel=1e-12)
    assert final.paper_reward == pytest.approx(summary.paper_reward, rel=1e-12)
    assert final.reward == pytest.approx(episode.reward, rel=1e-12)
    assert np.isfinite(final.mean_wait_min) and final.requests > 0
