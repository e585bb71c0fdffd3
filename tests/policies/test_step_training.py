"""Training per step: a "week" of training is one episode, of whatever steps the env has."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from savmarl.envs.core import EnvConfig
from savmarl.errors import SavmarlError
from savmarl.policies.config import LearnerConfig
from savmarl.policies.factory import learner_for_env, make_env
from savmarl.policies.training import check_resumable, train
from tests.policies.test_learners import one_way_city

SHORT = EnvConfig(actions="all", step_minutes=15, episode_steps=6)
CONFIG = LearnerConfig(weeks=2, learning_starts=1, batch_size=2, eval_weeks=1, eval_every=2)


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    path = tmp_path_factory.mktemp("steps") / "dqn.pt"
    return path, train(one_way_city(), CONFIG, env=SHORT, checkpoint=path)


def test_a_training_week_is_one_episode_of_the_envs_steps(trained):
    _, result = trained
    assert [record.week for record in result.weeks] == [0, 1]
    for record in [*result.weeks, *result.evaluations]:
        assert record.served + record.abandoned <= record.requests
    # the exploration schedule spans the run's steps, not its hours
    fleet_env = make_env(one_way_city(), CONFIG, SHORT)
    learner = learner_for_env(fleet_env, CONFIG)
    assert learner.episode_steps == 6
    assert learner.total_steps == 2 * 6
    hourly = learner_for_env(make_env(one_way_city(), CONFIG, EnvConfig(actions="all")), CONFIG)
    assert hourly.total_steps == 2 * 168


def test_training_on_every_step_length_reaches_the_end(tmp_path):
    for minutes in (5, 30):
        config = dataclasses.replace(CONFIG, weeks=1, eval_weeks=0, episode_hours=2)
        env = EnvConfig(actions="all", step_minutes=minutes)
        result = train(one_way_city(), config, env=env, checkpoint=tmp_path / f"{minutes}.pt")
        assert len(result.weeks) == 1


@pytest.mark.parametrize(
    "changed",
    [
        SHORT.replace(step_minutes=30),
        SHORT.replace(episode_steps=7),
        SHORT.replace(episode_steps=None),
    ],
    ids=["step", "episode steps", "a week of steps"],
)
def test_a_resume_with_another_step_or_episode_is_refused(trained, changed):
    path, _ = trained
    with pytest.raises(SavmarlError, match=r"^env\.(step_minutes|episode_steps) \(resuming"):
        check_resumable(path, one_way_city(), CONFIG, changed)
    assert len(check_resumable(path, one_way_city(), CONFIG, SHORT)) == 2


def test_a_city_with_fares_records_revenue_and_profit(tmp_path):
    city = one_way_city()
    fares = city.replace(fare_per_trip=np.full((24, 2, 2), 8.0), vehicle_cost_per_min=0.1)
    env = SHORT.replace(reward="profit")
    config = dataclasses.replace(CONFIG, weeks=1, eval_every=1)
    result = train(fares, config, env=env, checkpoint=tmp_path / "fares.pt")
    for record in (*result.weeks, *result.evaluations):
        assert record.revenue == pytest.approx(8.0 * record.served) and record.revenue > 0
        assert record.profit == pytest.approx(
            record.revenue - record.vehicle_time_cost - record.empty_cost - record.parking_cost
        )
        assert record.reward == pytest.approx(record.profit)  # the profit reward
    # a city without fares: the records hold no revenue, as its files hold none
    plain = train(city, config, env=SHORT, checkpoint=tmp_path / "plain.pt")
    assert {r.revenue for r in plain.weeks} == {0.0} and {r.profit for r in plain.weeks} == {0.0}
