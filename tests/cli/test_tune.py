"""``savmarl tune``: an Optuna study of tiny trials that resumes, prunes on the evaluation
cost, evaluates on weeks disjoint from training, and writes a TOML that LearnerConfig takes."""

from __future__ import annotations

import subprocess
import sys
import tomllib

import pytest

from savmarl import ConfigError
from savmarl.cli import main
from savmarl.experiments.tune import (
    TuneArgs,
    read_trials_csv,
    tune,
)
from savmarl.policies.algorithms import ALGORITHMS
from savmarl.policies.checkpoint import load_checkpoint
from savmarl.policies.config import LearnerConfig
from savmarl.policies.seeds import EVAL_SEED_OFFSET, training_seeds, validation_seeds
from savmarl.scenario import save_scenario
from tests.policies.test_learners import one_way_city

pytest.importorskip("optuna")


@pytest.fixture
def city(tmp_path):
    return str(save_scenario(one_way_city(), tmp_path / "one_way"))


def test_tuning_weeks_are_neither_training_nor_evaluation_weeks():
    training = training_seeds(0, 200)
    seeds = validation_seeds(5, training)
    assert len(set(seeds)) == 5 and not set(seeds) & training
    assert max(seeds) < EVAL_SEED_OFFSET  # the evaluation weeks' seeds start there
    # a seed that collides is skipped, whatever the training set holds
    assert validation_seeds(2, {seeds[0]}) == seeds[1:3]


@pytest.mark.parametrize("algorithm", sorted(ALGORITHMS))
def test_every_search_space_draws_valid_configurations(algorithm):
    optuna = pytest.importorskip("optuna")
    from savmarl.experiments.tune import suggest

    study = optuna.create_study(sampler=optuna.samplers.RandomSampler(seed=0))
    for _ in range(20):
        trial = study.ask()
        entry = ALGORITHMS[algorithm]
        LearnerConfig(
            algorithm=algorithm, network=entry.networks[0], **suggest(trial, entry.search_space)
        )
        study.tell(trial, 0.0)


def _tiny(out, city, trials: int) -> TuneArgs:
    return TuneArgs(
        algorithm="ppo", out=str(out), scenario=city, trials=trials, weeks=2, eval_every=1,
        eval_weeks=1, actions="all", extra={"episode_hours": 24, "hidden": (16, 16)},
    )  # fmt: skip


def _check_best(out) -> None:
    rows = read_trials_csv(out / "trials.csv")
    assert [row["state"] for row in rows] == ["complete", "complete"]
    assert (out / "study.db").exists() and (out / "trials.png").stat().st_size > 0
    with open(out / "best.toml", "rb") as handle:
        best = tomllib.load(handle)
    config = LearnerConfig.from_dict(best["learner"])
    assert config.algorithm == "ppo" and config.hidden == (16, 16)
    # the env options that differ from EnvConfig's defaults: the trials ran on savmarl
    # train's env, the extended observation and the dollars per SAV
    assert best["env"] == {
        "actions": "all",
        "observation": "extended",
        "reward": "cost_per_vehicle",
    }
    trial = load_checkpoint(out / "trials" / "0" / "checkpoint.pt")
    assert (trial["observation"], trial["reward"]) == ("extended", "cost_per_vehicle")
    best_row = min(rows, key=lambda row: float(row["cost"]))
    assert config.learning_rate == float(best_row["learning_rate"])
    assert config.ppo_epochs == int(best_row["ppo_epochs"])


def test_tune_runs_two_trials_resumes_and_writes_a_config_that_loads(tmp_path, city):
    out = tmp_path / "study"
    assert tune(_tiny(out, city, 2)) == out / "best.toml"
    _check_best(out)
    rows = read_trials_csv(out / "trials.csv")
    # running it again with more trials resumes: the two trials are kept, one more runs
    tune(_tiny(out, city, 3))
    rows_again = read_trials_csv(out / "trials.csv")
    assert [row["trial"] for row in rows_again] == ["0", "1", "2"]
    assert rows_again[:2] == rows


@pytest.mark.slow
def test_the_tune_command_writes_its_files(tmp_path, city):
    out = tmp_path / "study"
    command = [
        sys.executable, "-m", "savmarl.cli", "tune", "ppo", "--scenario", city, "--trials", "2",
        "--weeks", "2", "--eval-every", "1", "--actions", "all", "--set", "episode_hours=24",
        "--set", "hidden=[16, 16]", "--eval-weeks", "1", "--out", str(out),
    ]  # fmt: skip
    done = subprocess.run(command, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    assert "best configuration" in done.stdout
    _check_best(out)


def test_a_resumed_study_refuses_other_settings(tmp_path, city):
    out = tmp_path / "study"
    args = dict(algorithm="vdn", out=str(out), scenario=city, weeks=1, eval_weeks=1, actions="all")
    extra = {"episode_hours": 12, "learning_starts": 1}
    tune(TuneArgs(trials=1, **args, extra=extra))
    with pytest.raises(ConfigError, match=r"weeks \(resuming .*study.db\): got 2"):
        tune(TuneArgs(trials=2, **{**args, "weeks": 2}, extra=extra))
    # a study made before it recorded its env ran on the study's observation and reward
    optuna = pytest.importorskip("optuna")
    study = optuna.load_study(study_name="savmarl-vdn", storage=f"sqlite:///{out / 'study.db'}")
    settings = study.user_attrs["settings"]
    study.set_user_attr("settings", {k: v for k, v in settings.items() if k != "observation"})
    with pytest.raises(ConfigError, match=r"observation \(resuming .*\): got 'extended'.*'study'"):
        tune(TuneArgs(trials=2, **args, extra=extra))
    tune(TuneArgs(trials=2, **args, observation="study", extra=extra))  # as it was made


def test_an_interrupted_trial_is_retried_with_its_parameters(tmp_path, city):
    optuna = pytest.importorskip("optuna")
    from savmarl.experiments.tune import _open_study

    out = tmp_path / "study"
    args = TuneArgs(
        algorithm="reinforce", out=str(out), scenario=city, trials=1, weeks=1, eval_weeks=1,
        actions="all", extra={"episode_hours": 12},
    )  # fmt: skip
    out.mkdir()
    study = _open_study(optuna, args, out)
    cut = study.ask({"learning_rate": optuna.distributions.FloatDistribution(1e-4, 1e-2, log=True)})
    assert cut.number == 0  # left running, as a killed tune leaves it
    tune(args)
    trials = _open_study(optuna, args, out).get_trials()
    assert [t.state.name for t in trials] == ["FAIL", "COMPLETE"]
    assert trials[1].params["learning_rate"] == trials[0].params["learning_rate"]


@pytest.mark.parametrize(
    ("field", "value"),
    [("algorithm", "td3"), ("trials", 0), ("eval_weeks", 0), ("decision", "teleport"),
     ("workers", 2)],
)  # fmt: skip
def test_bad_tune_options_are_config_errors(tmp_path, field, value):
    with pytest.raises(ConfigError) as error:
        TuneArgs(**{"algorithm": "ppo", "out": str(tmp_path), field: value})
    assert error.value.field == field


def test_set_cannot_override_the_studys_own_options(tmp_path):
    with pytest.raises(ConfigError, match="the --weeks option"):
        TuneArgs(algorithm="ppo", out=str(tmp_path), extra={"weeks": 3})
    with pytest.raises(ConfigError) as error:
        TuneArgs(algorithm="ppo", out=str(tmp_path), extra={"gamma": 2.0})
    assert error.value.field == "gamma"


def test_dqn_cannot_be_tuned_on_a_box_decision(tmp_path):
    with pytest.raises(ConfigError, match="is learnt by ppo"):
        TuneArgs(algorithm="dqn", out=str(tmp_path), decision="rebalance")


def test_the_cli_reports_a_bad_value_in_one_line(tmp_path, capsys):
    with pytest.raises(SystemExit) as stop:
        main(["tune", "ppo", "--trials", "0", "--out", str(tmp_path)])
    assert stop.value.code == 2 and len(capsys.readouterr().err.strip().splitlines()) == 1
