"""The experiments: statistics, runs, resuming after SIGKILL, backends, and every command."""

from __future__ import annotations

import csv
import json
import math
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from savmarl.envs.core import EnvConfig
from savmarl.errors import ConfigError
from savmarl.experiments.backends import run_specs
from savmarl.experiments.headline import BEST_BASELINE, evaluation_table
from savmarl.experiments.results import (
    COLUMNS,
    EvaluationRow,
    Evaluations,
    collect_evaluations,
    written,
)
from savmarl.experiments.runs import Arm, RunSpec, execute
from savmarl.experiments.stats import best_of, estimate, improvement, t_quantile
from savmarl.policies.config import LearnerConfig
from savmarl.policies.records import read_weeks_csv
from savmarl.policies.seeds import week_seed
from tests.commands import in_process

PNG = b"\x89PNG\r\n\x1a\n"
# The quick experiments below check the commands' plumbing, which one evaluation week and one
# validation week per evaluation exercise as the default 5 of each do (test_exp2_defaults checks
# those defaults): fewer weeks to play. Every run compared with exp2_quick takes the same.
ONE_WEEK_EVALUATIONS = ("--set", "learner.eval_weeks=1", "--set", "learner.validation_weeks=1")


def savmarl(*args: str, timeout: float = 300) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "savmarl.cli", *args],
        capture_output=True,
        text=True,
        timeout=timeout,
    )


def read_csv(path: Path) -> list[dict[str, str]]:
    with open(path, newline="") as handle:
        return list(csv.DictReader(handle))


def temporary_files(folder: Path) -> list[Path]:
    return [
        Path(root) / name
        for root, _, names in os.walk(folder)
        for name in names
        if name.endswith(".tmp")
    ]


def check_outputs(out: Path, runs: int, weeks: int, figures: tuple[str, ...]) -> dict:
    """The files every experiment writes, and their shapes."""
    rows = read_csv(out / "results.csv")
    assert list(rows[0]) == written(COLUMNS, fares=False)  # no city here has fares
    assert len(rows) == runs * weeks
    assert len({row["run_id"] for row in rows}) == runs
    assert all(math.isfinite(float(row["reward"])) for row in rows)
    summary = json.loads((out / "summary.json").read_text())
    assert {"experiment", "scenario", "budget"} <= set(summary)
    for name in figures:
        data = (out / name).read_bytes()
        assert data.startswith(PNG), name
        import matplotlib.image

        assert matplotlib.image.imread(out / name).ndim == 3
    report = (out / "report.md").read_text()
    assert "---:|" in report  # at least one Markdown table
    for name in figures:
        assert f"]({name})" in report
    assert not temporary_files(out)
    return summary


# ---------------------------------------------------------------------------------- stats
def test_estimate_is_the_mean_with_a_student_t_interval():
    value = estimate([1.0, 2.0, 3.0])
    assert value.mean == 2.0
    assert value.std == pytest.approx(1.0)
    # t(0.975, 2) = 4.302653; half-width 4.302653 * 1 / sqrt(3)
    assert value.ci95 == pytest.approx(4.302653 / math.sqrt(3), rel=1e-6)
    assert (value.low, value.high) == pytest.approx((2 - 2.484138, 2 + 2.484138), rel=1e-6)
    assert t_quantile(1) == pytest.approx(12.706205, rel=1e-6)
    assert t_quantile(30) == pytest.approx(2.042272, rel=1e-6)
    five = estimate([-1270.0, -1280.0, -1275.0, -1265.0, -1290.0])
    # mean -1276, sample std sqrt(92.5) = 9.6177, t(0.975, 4) = 2.776445
    assert five.mean == pytest.approx(-1276.0)
    assert five.ci95 == pytest.approx(2.776445 * math.sqrt(92.5) / math.sqrt(5), rel=1e-6)


def test_one_value_has_no_interval():
    value = estimate([5.0])
    assert value.mean == 5.0 and value.n == 1
    assert math.isnan(value.std) and math.isnan(value.ci95)
    assert value.as_dict()["ci95"] is None


def test_best_of_seeds_takes_the_highest_reward_week_by_week():
    assert best_of([[-3.0, -1.0, -5.0], [-2.0, -4.0, -6.0]]).tolist() == [-2.0, -1.0, -5.0]
    with pytest.raises(ValueError):
        best_of([1.0, 2.0])


def test_improvement_follows_the_study_sign_convention():
    # rewards are negative costs: less negative is better, and a positive improvement
    assert improvement(-1270.0, -1290.0) == pytest.approx(20 / 1290 * 100)
    assert improvement(-1290.0, -1270.0) == pytest.approx(-20 / 1270 * 100)
    assert improvement(110.0, 100.0) == pytest.approx(10.0)
    assert math.isnan(improvement(1.0, 0.0))


# ---------------------------------------------------------------------------------- runs
def test_run_ids_are_stable_and_unique():
    spec = RunSpec("train", "dqn", seed=3, weeks=10)
    assert spec.run_id == RunSpec("train", "dqn", seed=3, weeks=10).run_id
    assert spec.run_id.startswith("dqn-centralised-nearest4-seed3-")
    assert spec.run_id != RunSpec("train", "dqn", seed=4, weeks=10).run_id
    assert spec.run_id != RunSpec("train", "ddqn", seed=3, weeks=10).run_id
    assert (
        RunSpec("baseline", "stay", env=EnvConfig(actions="all", k=7)).k == 0
    )  # all zones ignore k
    assert RunSpec("baseline", "lp", fleet_size=500).run_id.startswith("lp-nearest4-fleet500-")


def test_run_ids_follow_the_resolved_configuration():
    """The id digests every env option and learner field, defaults included; the readable
    fields list only the env options that differ from their defaults."""
    plain = RunSpec("train", "dqn", seed=1)
    assert RunSpec("train", "dqn", seed=1, env=EnvConfig(reward="paper")).run_id == plain.run_id
    changed = RunSpec("train", "dqn", seed=1, env=EnvConfig(reward="total_cost"))
    assert changed.run_id != plain.run_id
    assert changed.as_dict()["reward"] == "total_cost" and "reward" not in plain.as_dict()
    tuned = RunSpec("train", "dqn", seed=1, learner=(("gamma", 0.5),))
    assert tuned.run_id != plain.run_id and tuned.as_dict()["learner.gamma"] == 0.5
    assert tuned.resolved()["learner"]["gamma"] == 0.5
    assert plain.resolved()["learner"]["gamma"] == LearnerConfig().gamma
    assert tuned.run_id == RunSpec("train", "dqn", seed=1, learner=(("gamma", 0.5),)).run_id
    # a fixed policy reads the study's observation whatever the env says
    stay = RunSpec("baseline", "stay", env=EnvConfig(observation="extended"))
    assert stay.run_id == RunSpec("baseline", "stay").run_id


def test_a_changed_default_changes_the_run_id(monkeypatch):
    before = RunSpec("train", "dqn", seed=1).run_id
    monkeypatch.setattr(RunSpec, "resolved", lambda self: {"learner": {"gamma": 0.1}})
    assert RunSpec("train", "dqn", seed=1).run_id != before


def test_run_specs_refuse_learner_settings_they_own_or_do_not_take():
    with pytest.raises(ConfigError, match="learner.weeks"):
        RunSpec("train", "dqn", learner=(("weeks", 3),))
    with pytest.raises(ConfigError, match="gamma"):
        RunSpec("train", "dqn", learner=(("gamma", 3.0),))
    with pytest.raises(ConfigError, match="baseline"):
        RunSpec("baseline", "stay", learner=(("gamma", 0.5),))


@pytest.mark.parametrize(
    "fields",
    [
        {"kind": "eval", "method": "dqn"},
        {"kind": "train", "method": "imbalance"},
        {"kind": "baseline", "method": "nope"},
        {"kind": "baseline", "method": "stay", "sharing": "shared"},
        {"kind": "train", "method": "dqn", "weeks": 0},
        {"kind": "train", "method": "dqn", "seed": -1},
        {"kind": "baseline", "method": "stay", "fleet_size": 0},
        {"kind": "baseline", "method": "stay", "env": {"actions": "all"}},
        {"kind": "baseline", "method": "stay", "env": EnvConfig(episode_hours=24)},
    ],
)
def test_bad_run_specs_are_refused(fields):
    with pytest.raises(ConfigError):
        RunSpec(**fields)


def evaluation_rows(arm: str, kind: str, method: str, costs: list[float]) -> list[EvaluationRow]:
    """One final evaluation week per seed, of the given costs (the columns the headline does
    not read are 0)."""
    return [
        EvaluationRow(
            experiment="exp2", scenario="atlanta21", arm=arm, run_id=f"{arm}-{seed}", kind=kind,
            method=method, seed=seed, after_week=3, eval_week=0, total_cost=cost,
            paper_reward=-cost, reward=0.0, wait_cost=0.0, empty_cost=0.0, parking_cost=0.0,
            requests=0, served=0, abandoned=0, mean_wait_min=1.0, empty_km=2.0,
            empty_km_share=0.0, utilisation=0.0, relocations=3,
        )
        for seed, cost in enumerate(costs)
    ]  # fmt: skip


def test_the_headline_reports_the_evaluation_a_runs_validation_weeks_chose(tmp_path):
    tiny3 = str(Path(__file__).resolve().parents[2] / "examples" / "tiny3")
    settings = (("episode_hours", 24), ("eval_every", 1), ("eval_weeks", 1),
                ("learning_starts", 10), ("validation_weeks", 1))  # fmt: skip
    spec = RunSpec("train", "dqn", weeks=4, scenario=tiny3, env=EnvConfig(k=2), learner=settings)
    folder = execute(spec, tmp_path / "runs")
    with open(folder / "validation.csv", newline="", encoding="utf-8") as handle:
        validation = {int(r["after_week"]): float(r["total_cost"]) for r in csv.DictReader(handle)}
    done = json.loads((folder / "done.json").read_text())
    assert done["reported_after_week"] == min(validation, key=validation.get)
    path = tmp_path / "evaluation.csv"
    collect_evaluations([Arm("DQN", spec)], tmp_path / "runs", path, "exp2")
    evaluations = Evaluations.read(path)
    reported = [row for row in evaluations.rows if row.reported == 1]
    assert [row.after_week for row in reported] == [done["reported_after_week"]]
    assert evaluations.reported("DQN").tolist() == [reported[0].total_cost]
    # an evaluation.csv from before the column: the final evaluation
    lines = path.read_text().splitlines(keepends=True)
    older = tmp_path / "older.csv"
    older.write_text("".join(line.rsplit(",", 1)[0] + "\n" for line in lines))
    evaluations = Evaluations.read(older)
    assert {row.reported for row in evaluations.rows} == {None}
    last = max(evaluations.rows, key=lambda row: row.after_week)
    assert evaluations.reported("DQN").tolist() == [last.total_cost]


def test_the_headline_judges_against_the_best_baseline_and_the_oracle():
    evaluations = Evaluations(
        evaluation_rows("imbalance", "baseline", "imbalance", [104.0, 104.0])
        + evaluation_rows("DQN", "train", "dqn", [95.0, 97.0])
        + evaluation_rows("stay", "baseline", "stay", [100.0, 100.0])
        + evaluation_rows("oracle", "baseline", "oracle", [80.0])  # evaluated once
    )
    table, data = evaluation_table(
        evaluations, ["imbalance", "DQN", "stay"], ("imbalance", BEST_BASELINE)
    )
    by_method = {row["method"]: row for row in data}
    assert list(by_method) == ["imbalance", "DQN", "stay", "oracle"]  # the planner follows
    assert {row["best_baseline"] for row in data} == {"stay"}  # cheaper than imbalance; the
    # oracle is cheaper still but sees the coming clients
    dqn = by_method["DQN"]
    assert dqn["cost_saving_vs_stay_pct"]["mean"] == pytest.approx(4.0)  # 5% and 3% saved
    assert dqn["cost_saving_vs_imbalance_pct"]["mean"] == pytest.approx((9 / 104 + 7 / 104) * 50)
    assert dqn["stay_to_oracle_gap_closed_pct"]["mean"] == pytest.approx(20.0)  # 4 of 20 dollars
    assert by_method["oracle"]["stay_to_oracle_gap_closed_pct"]["mean"] == pytest.approx(100.0)
    assert by_method["stay"]["cost_saving_vs_stay_pct"] is None
    # against a policy played once, every seed is paired with its one value
    _, data = evaluation_table(evaluations, ["DQN"], ("oracle", BEST_BASELINE))
    assert data[0]["cost_saving_vs_oracle_pct"]["n"] == 2
    assert "vs best baseline, stay (%)" in table and "gap closed, stay to oracle (%)" in table
    # the reference the best baseline: one column, and every row as wide as the header
    table, _ = evaluation_table(evaluations, ["stay", "DQN"], ("stay", BEST_BASELINE))
    widths = {line.count("|") for line in table.splitlines()}
    assert len(widths) == 1 and "vs stay, the best baseline (%)" in table


def test_the_headline_compares_against_the_arms_an_experiment_declares():
    evaluations = Evaluations(
        evaluation_rows("DQN", "train", "dqn", [95.0, 97.0])
        + evaluation_rows("stay", "baseline", "stay", [100.0, 100.0])
        + evaluation_rows("oracle", "baseline", "oracle", [80.0])
    )
    against = ("oracle", "stay", "mpc", BEST_BASELINE)  # mpc was not evaluated: no column
    table, data = evaluation_table(evaluations, ["DQN", "stay"], against)
    header = table.splitlines()[0]
    assert header.index("vs oracle (%)") < header.index("vs stay, the best baseline (%)")
    assert "mpc" not in header and "vs best baseline" not in header
    dqn = data[0]
    assert dqn["cost_saving_vs_oracle_pct"]["mean"] == pytest.approx(-20.0)  # -15/80, -17/80
    assert "cost_saving_vs_mpc_pct" not in dqn
    _, data = evaluation_table(evaluations, ["DQN", "stay"], ())  # nothing to be against
    assert [key for key in data[0] if key.startswith("cost_saving")] == []


def test_a_baseline_of_no_weeks_plays_only_the_evaluation_weeks(tmp_path):
    spec = RunSpec("baseline", "stay", weeks=0, baseline_eval_weeks=1)
    folder = execute(spec, tmp_path)
    assert read_weeks_csv(folder / "weeks.csv") == []
    assert len(read_csv(folder / "evaluation.csv")) == 1


def test_a_baseline_sees_the_clients_of_the_training_week(tmp_path):
    train = execute(RunSpec("train", "dqn", seed=5, weeks=1), tmp_path)
    stay = execute(RunSpec("baseline", "stay", seed=5, weeks=1), tmp_path)
    trained, fixed = read_weeks_csv(train / "weeks.csv"), read_weeks_csv(stay / "weeks.csv")
    # demand has its own stream: the same env seed gives the same requests, whatever the policy
    assert trained[0].requests == fixed[0].requests
    assert week_seed(5, 0) != week_seed(5, 1)


def test_a_half_finished_baseline_run_resumes_to_the_same_files(tmp_path):
    spec = RunSpec("baseline", "imbalance", seed=1, weeks=2)
    whole = execute(spec, tmp_path / "a")
    part = execute(spec, tmp_path / "b")
    # make b look killed after its first week: no done.json, one row in weeks.csv
    (part / "done.json").unlink()
    lines = (part / "weeks.csv").read_text().splitlines(keepends=True)
    (part / "weeks.csv").write_text("".join(lines[:2]))
    seen = []
    execute(spec, tmp_path / "b", on_week=lambda record: seen.append(record.week))
    assert seen == [1]  # only the missing week was simulated
    for name in ("weeks.csv", "done.json", "spec.json"):
        assert (part / name).read_bytes() == (whole / name).read_bytes()


def test_one_run_executed_twice_at_once_is_simulated_once(tmp_path):
    # as when a rerun starts while a killed experiment's pool worker still finishes its run
    spec = RunSpec("baseline", "stay", seed=4, weeks=1)
    weeks = []
    threads = [
        threading.Thread(target=execute, args=(spec, tmp_path), kwargs={"on_week": weeks.append})
        for _ in range(2)
    ]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    assert len(weeks) == 1
    assert len(read_weeks_csv(tmp_path / spec.run_id / "weeks.csv")) == 1
    assert not temporary_files(tmp_path)


@pytest.mark.slow  # starting Ray takes most of its 20 s on two cores
def test_ray_local_mode_gives_the_local_backends_files(tmp_path):
    pytest.importorskip("ray")
    specs = [
        RunSpec("train", "reinforce", seed=2, weeks=1),
        RunSpec("baseline", "imbalance", seed=2, weeks=1),
    ]
    run_specs(specs, tmp_path / "local", progress=False)
    run_specs(specs, tmp_path / "ray", backend="ray", workers=2, progress=False)
    for spec in specs:
        for name in ("weeks.csv", "done.json"):
            local = (tmp_path / "local" / spec.run_id / name).read_bytes()
            assert (tmp_path / "ray" / spec.run_id / name).read_bytes() == local


# ---------------------------------------------------------------------------------- commands
@pytest.fixture(scope="module")
def exp2_quick(tmp_path_factory, run_store) -> Path:
    """An uninterrupted ``exp2 --quick`` run, the reference of the resume and worker tests
    (which run theirs in their own run folders: they test the computing)."""
    out = tmp_path_factory.mktemp("exp2") / "out"
    result = savmarl(
        "experiment", "exp2", "--quick", *ONE_WEEK_EVALUATIONS, "--out", str(out), "--runs",
        str(run_store),
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    assert "report:" in result.stdout
    assert "runs" in result.stderr and "100%" in result.stderr  # the progress bars
    return out


@pytest.mark.parametrize("command", ["exp1", "exp2", "decentral", "fleet-size"])
def test_every_experiment_has_help(command, capsys):
    assert in_process("experiment", command, "--help") == 0
    out = capsys.readouterr().out
    assert "usage: savmarl experiment" in out
    assert "--quick" in out and "--backend" in out


def test_exp2_quick_writes_the_study_tables(exp2_quick):
    # 6 arms (imbalance, 3 learners, lp, stay) x 2 seeds x 2 weeks
    summary = check_outputs(exp2_quick, 12, 2, ("learning_curves.png", "component_costs.png"))
    assert [row["method"] for row in summary["study_table"]] == [
        "imbalance",
        "DQN",
        "DDQN",
        "REINFORCE",
        "LP",
        "stay",
    ]
    assert summary["honest_table"][1]["improvement_over_imbalance_pct"]["n"] == 2
    report = (exp2_quick / "report.md").read_text()
    assert "best of seeds 0 and 1" in report and "mean ± 95% interval" in report
    rows = read_csv(exp2_quick / "results.csv")
    requests = {}
    for row in rows:  # every method sees the same clients in the same (seed, week)
        assert requests.setdefault((row["seed"], row["week"]), row["requests"]) == row["requests"]


def test_exp1_quick(tmp_path, run_store):
    out = tmp_path / "exp1"
    result = savmarl(
        "experiment",
        "exp1",
        "--quick",
        *ONE_WEEK_EVALUATIONS,
        "--weeks",
        "1",
        "--algorithms",
        "dqn,reinforce",
        "--out",
        str(out),
        "--runs",
        str(run_store),
        "--no-progress",
    )
    assert result.returncode == 0, result.stderr
    # one week is under DQN's learning_starts: one note says so, and nothing else is printed
    notes = result.stderr.splitlines()
    assert len(notes) == 1 and "note: learner.learning_starts=500 exceeds" in notes[0], notes
    # 2 learners x 2 action spaces, and stay beside them, x 2 seeds
    summary = check_outputs(out, 10, 1, ("learning_curves.png", "component_costs.png"))
    assert [row["algorithm"] for row in summary["study_table"]] == ["dqn", "reinforce"]
    assert {row["best_baseline"] for row in summary["evaluation"]} == {"stay"}
    row = summary["study_table"][0]
    assert row["improvement_pct"] == pytest.approx(improvement(row["nearest"], row["all_zones"]))
    assert "improvement (%)" in (out / "report.md").read_text()


def test_decentral_quick(tmp_path, run_store):
    out = tmp_path / "decentral"
    result = savmarl(
        "experiment", "decentral", "--quick", *ONE_WEEK_EVALUATIONS, "--weeks", "1",
        "--algorithms", "dqn",
        "--out", str(out), "--runs", str(run_store), "--no-progress",
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    summary = check_outputs(out, 8, 1, ("learning_curves.png", "component_costs.png"))
    assert [row["sharing"] for row in summary["table"]] == ["centralised", "shared", "independent"]
    headline = {row["method"]: row for row in summary["evaluation"]}
    assert "cost_saving_vs_DQN, centralised planner_pct" in headline["stay"]


def test_fleet_size_quick(tmp_path, run_store):
    out = tmp_path / "fleet"
    result = savmarl(
        "experiment",
        "fleet-size",
        "--quick",
        "--policy",
        "stay",
        "--out",
        str(out),
        "--runs",
        str(run_store),
        "--no-progress",
    )
    assert result.returncode == 0, result.stderr
    summary = check_outputs(out, 2, 1, ("fleet_size.png", "component_costs.png"))
    assert [f["fleet_size"] for f in summary["fleets"]] == [600, 1000]
    trips = summary["fleets"][1]["kpis"]["trips_per_sav_per_day"]["mean"]
    assert 5 < trips < 100
    assert "smallest_fleet_meeting_target" in summary
    assert "trips/SAV/day" in (out / "report.md").read_text()


def test_fleet_size_runs_a_trained_policy(exp2_quick, run_store, tmp_path):
    rows = read_csv(exp2_quick / "results.csv")
    dqn = next(r for r in rows if r["arm"] == "DQN" and r["seed"] == "0")
    checkpoint = run_store / dqn["run_id"] / "checkpoint.pt"
    out = tmp_path / "fleet"
    result = savmarl(
        "experiment",
        "fleet-size",
        "--quick",
        "--policy",
        "dqn",
        "--checkpoint",
        str(checkpoint),
        "--fleets",
        "900",
        "--out",
        str(out),
        "--no-progress",
    )
    assert result.returncode == 0, result.stderr
    assert json.loads((out / "summary.json").read_text())["fleets"][0]["fleet_size"] == 900


@pytest.mark.parametrize(
    "args",
    [
        ("exp1", "--seeds", "1"),
        ("exp2", "--algorithms", "dqn,sarsa"),
        ("exp2", "--weeks", "0"),
        ("exp1", "--address", "127.0.0.1:6379"),
        ("decentral", "--sharing", "everyone"),
        ("fleet-size", "--fleets", "lots"),
        ("fleet-size", "--fleets", "999999"),
        ("fleet-size", "--policy", "dqn"),
        ("fleet-size", "--target-served", "1.5"),
        ("exp2", "--scenario", "atlantis"),
    ],
)
def test_bad_options_are_one_line_and_exit_2(args, tmp_path, capsys):
    assert in_process("experiment", *args, "--out", str(tmp_path / "out"), "--no-progress") == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1, err
    assert err.startswith("savmarl experiment")


def test_a_bad_option_in_a_subprocess_has_no_traceback(tmp_path):
    result = savmarl("experiment", "exp1", "--seeds", "1", "--out", str(tmp_path / "out"))
    assert result.returncode == 2
    assert result.stderr.strip() == (
        "savmarl experiment: error: seeds: got 1, expected at least 2 (the best of 2)"
    )


@pytest.mark.slow  # about 30-60 s: `make test-all` runs it
def test_workers_give_the_serial_results(exp2_quick, tmp_path):
    out = tmp_path / "pool"
    result = savmarl(
        "experiment", "exp2", "--quick", *ONE_WEEK_EVALUATIONS, "--workers", "2", "--out", str(out)
    )
    assert result.returncode == 0, result.stderr
    for name in ("results.csv", "summary.json", "report.md"):
        assert (out / name).read_bytes() == (exp2_quick / name).read_bytes(), name


@pytest.mark.slow  # about 30-60 s: `make test-all` runs it
def test_sigkill_then_rerun_gives_the_uninterrupted_results(exp2_quick, tmp_path):
    out = tmp_path / "killed"
    command = [
        sys.executable,
        "-m",
        "savmarl.cli",
        "experiment",
        "exp2",
        "--quick",
        *ONE_WEEK_EVALUATIONS,
        "--out",
        str(out),
        "--no-progress",
    ]
    process = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    runs = out / "runs"
    deadline = time.monotonic() + 240
    try:
        # kill in the middle of a training run: one week checkpointed, the run not complete
        while time.monotonic() < deadline and process.poll() is None:
            half = [
                d
                for d in runs.glob("*-centralised-*")
                if (d / "checkpoint.pt").exists() and not (d / "done.json").exists()
            ]
            if half:
                break
            time.sleep(0.01)
        assert process.poll() is None, "the run ended before it could be killed"
        process.send_signal(signal.SIGKILL)
    finally:
        process.wait(timeout=30)
    assert process.returncode == -signal.SIGKILL
    complete = {
        d.name: (d / "done.json").stat().st_mtime_ns
        for d in runs.glob("*/")
        if (d / "done.json").exists()
    }
    assert complete  # the baselines before it completed
    assert not (out / "results.csv").exists()

    result = savmarl(
        "experiment", "exp2", "--quick", *ONE_WEEK_EVALUATIONS, "--out", str(out), "--no-progress"
    )
    assert result.returncode == 0, result.stderr
    for name, mtime in complete.items():  # completed runs were not redone
        assert (runs / name / "done.json").stat().st_mtime_ns == mtime
    for name in ("results.csv", "summary.json", "report.md"):
        assert (out / name).read_bytes() == (exp2_quick / name).read_bytes(), name
    assert not temporary_files(out)

    again = savmarl(
        "experiment", "exp2", "--quick", *ONE_WEEK_EVALUATIONS, "--out", str(out), "--no-progress"
    )
    assert again.returncode == 0, again.stderr  # a finished experiment redoes nothing
    assert (out / "results.csv").read_bytes() == (exp2_quick / "results.csv").read_bytes()


def test_exp2_references_play_the_evaluation_weeks_only(tmp_path):
    from savmarl.experiments import exp2

    args = exp2.Args(out=str(tmp_path), seeds=3, weeks=4, references=("mpc", "oracle"))
    references = [arm.spec for arm in exp2.build_arms(args) if arm.label in ("mpc", "oracle")]
    assert [(s.method, s.seed, s.weeks) for s in references] == [
        ("mpc", 0, 0), ("mpc", 1, 0), ("mpc", 2, 0), ("oracle", 0, 0)  # the oracle draws nothing
    ]  # fmt: skip
    with pytest.raises(ConfigError, match="references"):
        exp2.Args(out=str(tmp_path), seeds=2, references=("stay",))  # already a baseline


def test_tuned_runs_take_their_algorithms_shipped_settings_under_the_experiments(tmp_path):
    from savmarl.experiments import exp2
    from savmarl.policies.settings import read_settings

    shipped = dict(read_settings("atlanta21-dqn").learner)
    args = exp2.Args(out=str(tmp_path), algorithms=("dqn",), tuned=True, set=("gamma=0.5",))
    dqn = next(arm.spec for arm in exp2.build_arms(args) if arm.spec.kind == "train")
    # --set over the tuned file, over the experiments' choice on validation weeks
    assert dict(dqn.learner) == {"validation_weeks": 5, **shipped, "gamma": 0.5}
    assert dqn.learner_config().learning_rate == shipped["learning_rate"]
    with pytest.raises(ConfigError, match="tuned"):  # no shipped file: stop before any run
        exp2.Args(out=str(tmp_path), algorithms=("dqn", "vdn"), tuned=True)
