"""TensorBoard event files of the experiments' training runs and of the tuning trials: they
are written beside the results and change none of them, nor any run id."""

from __future__ import annotations

import pytest

from savmarl.envs.core import EnvConfig
from savmarl.experiments.runs import DONE, EVALUATION, SPEC, WEEKS, RunSpec, execute
from savmarl.experiments.tune import TUNE_METRIC, TuneArgs, tune
from savmarl.scenario import save_scenario
from tests.policies.test_eventlog import read_events
from tests.policies.test_learners import one_way_city

pytest.importorskip("tensorboard")

SPEC_ARGS = dict(weeks=2, learner=(("episode_hours", 6), ("eval_weeks", 1),
                                   ("learning_starts", 2), ("batch_size", 4)))  # fmt: skip


@pytest.fixture
def city(tmp_path):
    return str(save_scenario(one_way_city(), tmp_path / "one_way"))


def test_a_training_run_logs_beside_the_same_results(tmp_path, city):
    spec = RunSpec("train", "dqn", scenario=city, env=EnvConfig(actions="all"), **SPEC_ARGS)
    logged = execute(spec, tmp_path / "logged")
    quiet = execute(spec, tmp_path / "quiet", tensorboard=False)
    assert logged.name == quiet.name == spec.run_id
    assert not (quiet / "tb").exists()
    for name in (WEEKS, EVALUATION, SPEC, DONE):
        assert (logged / name).read_bytes() == (quiet / name).read_bytes(), name
    scalars, plugins = read_events(logged / "tb")
    assert [step for step, _ in scalars["train/total_cost"]] == [1, 2]
    assert "eval/total_cost" in scalars and "_hparams_/experiment" in plugins


def test_each_tuning_trial_logs_its_own_run_with_hparams(tmp_path, city):
    out = tmp_path / "study"
    tune(TuneArgs(
        algorithm="vdn", out=str(out), scenario=city, trials=2, weeks=1, eval_weeks=1,
        actions="all", extra={"episode_hours": 12, "learning_starts": 1},
    ))  # fmt: skip
    for trial in ("0", "1"):
        scalars, plugins = read_events(out / "tb" / trial)
        assert TUNE_METRIC in scalars and "train/total_cost" in scalars
        assert {"_hparams_/experiment", "_hparams_/session_end_info"} <= plugins
