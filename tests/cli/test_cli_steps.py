"""The step options of the commands: --step-minutes, --episode-steps, --matching, --patience
and --protocol, and revenue and profit where a city has fares."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest

from savmarl.cli import build_parser
from savmarl.cli import simulate as simulate_command
from savmarl.cli.experiment import build_args
from savmarl.scenario import load_scenario
from tests.commands import in_process, one_line_error

TINY3 = Path(__file__).resolve().parents[2] / "examples" / "tiny3"
FARE_KEYS = ("revenue", "vehicle_time_cost", "profit", "empty_vehicle_hours")


def tiny3_with_fares():
    scenario = load_scenario(TINY3)
    n = scenario.n_zones
    return scenario.replace(fare_per_trip=np.full((24, n, n), 12.0), vehicle_cost_per_min=0.2)


def simulate_json(capsys, *options) -> dict:
    assert in_process("simulate", "--scenario", TINY3, "--k", 2, *options, "--json") == 0
    return json.loads(capsys.readouterr().out)


@pytest.mark.parametrize(
    ("command", "args", "needle"),
    [
        ("simulate", ["--step-minutes", "7"], "--step-minutes: expected whole minutes"),
        ("simulate", ["--step-minutes", "0"], "--step-minutes"),
        ("simulate", ["--step-minutes", "90"], "--step-minutes"),
        ("simulate", ["--episode-steps", "0"], "--episode-steps"),
        ("simulate", ["--matching", "nearest"], "--matching"),
        ("simulate", ["--patience", "forever"], "--patience"),
        ("simulate", ["--protocol", "rl5amod"], "protocol"),
        # atlanta21 has no fares: the protocol's profit reward is refused
        ("simulate", ["--scenario", "atlanta21", "--protocol", "rl4amod"], "fares"),
        # an option against the protocol's own value
        ("simulate", ["--protocol", "rl4amod", "--matching", "radius"], "matching"),
        ("simulate", ["--episode-steps", "3", "--weeks", "2"], "--weeks"),
        ("train", ["dqn", "--out", "o", "--step-minutes", "25"], "--step-minutes"),
        ("train", ["dqn", "--out", "o", "--patience", "none"], "--patience"),
        ("scenario headroom", [str(TINY3), "--step-minutes", "8"], "--step-minutes"),
        ("scenario headroom", [str(TINY3), "--episode-steps", "-1"], "--episode-steps"),
        ("experiment exp2", ["--out", "o", "--step-minutes", "11"], "--step-minutes"),
        ("experiment exp1", ["--out", "o", "--matching", "any"], "--matching"),
    ],
)
def test_a_bad_step_option_is_one_line(command, args, needle, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    if command == "simulate" and "--scenario" not in args:
        args = ["--scenario", str(TINY3), *args]
    assert in_process(*command.split(), *args) == 2
    assert needle in one_line_error(capsys, command)
    assert not (tmp_path / "o").exists()


def test_simulate_at_the_defaults_names_no_step_option(capsys):
    report = simulate_json(capsys)
    assert report["weeks"] == 1 and report["hours"] == 168
    for key in (*FARE_KEYS, "step_minutes", "episode_steps", "matching", "patience"):
        assert key not in report  # the study's report, as ever: tiny3 has no fares


def test_simulate_per_step_accounts_for_every_client(capsys):
    hourly = simulate_json(capsys, "--policy", "imbalance")
    fine = simulate_json(capsys, "--policy", "imbalance", "--step-minutes", "30")
    assert fine["step_minutes"] == 30 and fine["hours"] == 168 * 2
    # the same clients at any step (the demand's), each one accounted for
    assert fine["generated"] == hourly["generated"]
    assert fine["generated"] == fine["served"] + fine["abandoned"] + fine["still_waiting"]
    # per day and per hour by the steps' length: a week of trips per vehicle is a week's
    assert fine["trips_per_vehicle_per_day"] == pytest.approx(
        fine["served"] / load_scenario(TINY3).fleet_size / 7
    )


def test_simulate_plays_one_episode_of_set_steps(capsys):
    report = simulate_json(
        capsys, "--episode-steps", "20", "--step-minutes", "3", "--matching", "zone",
        "--patience", "step",
    )  # fmt: skip
    assert report["weeks"] is None and report["hours"] == 20
    assert (report["episode_steps"], report["matching"], report["patience"]) == (20, "zone", "step")
    assert len(report["weekly_reward"]) == 1
    assert report["generated"] == report["served"] + report["abandoned"] + report["still_waiting"]


def test_simulate_reports_revenue_and_profit_of_a_city_with_fares(capsys, monkeypatch):
    monkeypatch.setattr(simulate_command, "load_scenario", lambda name: tiny3_with_fares())
    report = simulate_json(capsys, "--protocol", "rl4amod")
    assert report["reward"] == "profit" and report["episode_steps"] == 20
    assert report["revenue"] == pytest.approx(12.0 * report["served"])
    assert report["profit"] == pytest.approx(
        report["revenue"] - report["vehicle_time_cost"] - report["empty_cost"]
        - report["parking_cost"]
    )  # fmt: skip
    assert report["vehicle_time_cost"] > 0
    assert in_process("simulate", "--scenario", TINY3, "--k", 2, "--protocol", "rl4amod") == 0
    text = capsys.readouterr().out
    assert "one episode of 20 steps" in text
    for label in ("revenue", "vehicle-time cost", "profit", "episode reward"):
        assert f"  {label}" in text


def test_train_takes_the_step_options(tmp_path, capsys):
    out = tmp_path / "run"
    run = [
        "train", "dqn", "--scenario", TINY3, "--k", 2, "--weeks", 2, "--out", out, "--quiet",
        "--no-tensorboard", "--set", "learner.eval_weeks=1", "--set", "learner.eval_every=2",
        "--set", "learner.learning_starts=1", "--episode-steps", 6,
    ]  # fmt: skip
    assert in_process(*run, "--step-minutes", 20) == 0, capsys.readouterr().err
    assert "cost $" in (said := capsys.readouterr().out) and " an episode of 6 steps, " in said
    assert "profit" not in said  # tiny3 has no fares
    config = json.loads((out / "config.json").read_text())
    assert config["env"]["step_minutes"] == 20 and config["env"]["episode_steps"] == 6
    with open(out / "weeks.csv", newline="") as handle:
        rows = list(csv.DictReader(handle))
    assert len(rows) == 2 and not set(FARE_KEYS) & set(rows[0])
    # the same folder with another step is another run: refused, in one line
    assert in_process(*run, "--step-minutes", 30) == 2
    assert "env.step_minutes (resuming" in one_line_error(capsys, "train")
    assert in_process(*run, "--step-minutes", 20, "--episode-steps", 7) == 2
    assert "env.episode_steps (resuming" in one_line_error(capsys, "train")


def test_train_on_a_city_with_fares_reports_its_profit(tmp_path, capsys):
    out = tmp_path / "brooklyn"
    code = in_process(
        "train", "ppo", "--scenario", "nyc_brooklyn", "--protocol", "rl4amod", "--weeks", 1,
        "--set", "learner.eval_weeks=1", "--out", out, "--quiet", "--no-tensorboard",
    )  # fmt: skip
    assert code == 0, capsys.readouterr().err
    said = capsys.readouterr().out
    assert " an episode of 20 steps, profit $" in said
    rows = list(csv.DictReader(open(out / "evaluation.csv", newline="")))
    assert float(rows[0]["revenue"]) > 0 and float(rows[0]["profit"]) == pytest.approx(
        float(rows[0]["reward"])
    )


def test_train_under_the_protocol_learns_the_profit(monkeypatch):
    from savmarl.cli.train import resolve_run
    from savmarl.policies.settings import LEARNING_ENV

    parser = build_parser()
    args = parser.parse_args(["train", "ppo", "--protocol", "rl4amod", "--out", "o"])
    _, env = resolve_run(args, LEARNING_ENV, tiny3_with_fares())
    assert (env.reward, env.episode_steps, env.matching, env.patience) == (
        "profit", 20, "zone", "step"
    )  # fmt: skip
    assert env.observation == LEARNING_ENV.observation  # the learning defaults stay
    args = parser.parse_args(["train", "ppo", "--protocol", "rl4amod", "--reward", "paper",
                              "--out", "o"])  # fmt: skip
    with pytest.raises(Exception, match="reward"):
        resolve_run(args, LEARNING_ENV, tiny3_with_fares())


def test_an_experiment_runs_every_arm_in_the_step_options(tmp_path):
    parser = build_parser()
    args = parser.parse_args(
        ["experiment", "exp2", "--out", str(tmp_path), "--scenario", str(TINY3),
         "--step-minutes", "15", "--episode-steps", "8", "--patience", "step"]
    )  # fmt: skip
    options = build_args(args)
    env = options.baseline_env(k=2)
    assert (env.step_minutes, env.episode_steps, env.patience, env.k) == (15, 8, "step", 2)
    assert options.learning_env("dqn").step_minutes == 15
    default = build_args(parser.parse_args(["experiment", "exp2", "--out", str(tmp_path)]))
    assert default.baseline_env(k=2).changed() == {"k": 2, "observation": "extended",
                                                   "reward": "cost_per_vehicle"}  # fmt: skip


def test_headroom_takes_the_step_options(monkeypatch, capsys):
    import savmarl.experiments.headroom as headroom

    seen = {}

    def run_headroom(scenario, **options):
        seen.update(options)
        return {}

    monkeypatch.setattr(headroom, "run_headroom", run_headroom)
    monkeypatch.setattr(headroom, "format_headroom", lambda report: "")
    assert in_process("scenario", "headroom", TINY3, "--step-minutes", "5", "--seeds", "1") == 0
    assert seen["step_minutes"] == 5
    seen.clear()
    args = ("scenario", "headroom", TINY3, "--seeds", "1", "--matching", "zone", "--patience")
    assert in_process(*args, "step") == 0
    assert (seen["matching"], seen["patience"]) == ("zone", "step")
    seen.clear()
    assert in_process("scenario", "headroom", TINY3, "--seeds", "1") == 0
    assert set(seen) == {"weeks", "seeds", "first_seed", "bound"}  # the call it always was


def test_headroom_refuses_in_one_line_an_option_its_study_does_not_take(monkeypatch, capsys):
    import savmarl.experiments.headroom as headroom

    def run_headroom(scenario, *, weeks=1, seeds=5, first_seed=0, bound=True):
        return {}

    monkeypatch.setattr(headroom, "run_headroom", run_headroom)
    monkeypatch.setattr(headroom, "format_headroom", lambda report: "")
    assert in_process("scenario", "headroom", TINY3, "--patience", "step") == 2
    assert "patience: got 'step'" in one_line_error(capsys, "scenario")
    assert in_process("scenario", "headroom", TINY3, "--seeds", "1") == 0
