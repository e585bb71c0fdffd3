"""Evaluation as a paper does it: the greedy policy on fixed weeks that training never sees."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from savmarl.envs.parallel import FleetPlannerParallelEnv
from savmarl.envs.planner import action_table
from savmarl.envs.rollout import play_episode, policy_env_config
from savmarl.policies import PolicyContext, make_policy
from savmarl.policies.checkpoint import load_checkpoint
from savmarl.policies.config import LearnerConfig
from savmarl.policies.records import mean_cost
from savmarl.policies.seeds import (
    EVAL_SEED_OFFSET,
    evaluation_seed,
    training_seeds,
    validation_seeds,
    week_seed,
)
from savmarl.policies.settings import LEARNING_ENV
from savmarl.policies.training import _PlannerView, train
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


# ------------------------------------------------ checkpoint selection on validation weeks
CHOOSING = dict(algorithm="dqn", weeks=6, eval_every=1, eval_weeks=1, validation_weeks=2, **SMALL)
"""A run whose validation weeks choose an earlier network than its last (checked below)."""


def test_validation_weeks_are_neither_training_nor_evaluation_weeks(monkeypatch):
    scenario = one_way_city()
    config = LearnerConfig(seed=5, weeks=4, eval_every=2, eval_weeks=2, validation_weeks=2, **SMALL)
    used = seeds_used(monkeypatch, scenario, config)
    training = [week_seed(5, w) for w in range(4)]
    evaluation = [evaluation_seed(i) for i in range(2)]
    validation = validation_seeds(2, training_seeds(5, 4))
    # each evaluation plays the evaluation weeks, then the validation weeks
    assert used == training[:2] + evaluation + validation + training[2:] + evaluation + validation
    assert len(set(validation)) == 2
    assert not set(validation) & (set(training) | set(evaluation))


@pytest.mark.parametrize("algorithm", ["dqn", "ppo"])
def test_the_run_reports_and_acts_with_the_network_its_validation_weeks_chose(algorithm, tmp_path):
    """Played from its checkpoint, in the observation it learnt on, the chosen network
    replays the reported evaluation to the last digit."""
    scenario = one_way_city()
    checkpoint = tmp_path / "run.pt"
    config = LearnerConfig(**{**CHOOSING, "algorithm": algorithm})
    result = train(scenario, config, env=ENV, checkpoint=checkpoint)
    by_week = {
        week: mean_cost([r for r in result.validations if r.after_week == week])
        for week in range(1, 7)
    }
    assert result.selected_week == min(by_week, key=by_week.get)  # the first of equals
    assert result.selected_week != 6, "the test needs a run that does not choose its last"
    assert result.reported_week == result.selected_week
    reported = result.reported_evaluation()
    assert [r.after_week for r in reported] == [result.selected_week]
    assert reported[0].total_cost != result.final_evaluation()[0].total_cost
    # the checkpoint keeps training's last state, and acts with the chosen network
    saved = load_checkpoint(checkpoint)
    assert saved["selected"]["after_week"] == result.selected_week
    policy = make_policy(
        algorithm, PolicyContext(scenario, action_table(scenario, "all"), checkpoint)
    )
    planner = FleetPlannerParallelEnv(scenario, policy_env_config(policy, ENV, 24))
    episode = play_episode(planner, policy, evaluation_seed(0), 0)
    cost = summarize(episode.hours, scenario.fleet_size).total_cost
    assert cost == pytest.approx(reported[0].total_cost, rel=1e-12)


def test_an_interrupted_run_resumes_its_validations_and_its_choice(tmp_path):
    scenario = one_way_city()
    whole = train(scenario, LearnerConfig(**CHOOSING), env=ENV)
    path = tmp_path / "run.pt"
    with pytest.raises(KeyboardInterrupt):

        def stop(record):
            if record.week == 3:  # after the chosen network's evaluation
                raise KeyboardInterrupt

        train(scenario, LearnerConfig(**CHOOSING), env=ENV, checkpoint=path, on_week=stop)
    second = train(scenario, LearnerConfig(**CHOOSING), env=ENV, checkpoint=path)
    assert second.validations == whole.validations
    assert second.selected_week == whole.selected_week
    assert second.evaluations == whole.evaluations


def test_validation_weeks_leave_the_ids_of_older_runs_alone():
    """A field added later is recorded only where set: the configs, and so the run ids and
    checkpoints, of runs made before it stay as they were."""
    assert "validation_weeks" not in LearnerConfig().as_dict()
    chosen = LearnerConfig(validation_weeks=3)
    assert chosen.as_dict()["validation_weeks"] == 3
    assert LearnerConfig.from_dict(chosen.as_dict()) == chosen
    assert LearnerConfig.from_dict(LearnerConfig().as_dict()) == LearnerConfig()
