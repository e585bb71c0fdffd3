"""An experiment whose runs decide in short steps over short episodes, end to end."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest

from savmarl.scenario import load_scenario
from tests.commands import in_process

TINY3 = Path(__file__).resolve().parents[2] / "examples" / "tiny3"


def read_csv(path: Path) -> list[dict[str, str]]:
    with open(path, newline="") as handle:
        return list(csv.DictReader(handle))


@pytest.fixture(scope="module")
def exp2_steps(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("exp2-steps")
    code = in_process(
        "experiment", "exp2", "--quick", "--scenario", TINY3, "--k", 2, "--out", out,
        "--step-minutes", 20, "--episode-steps", 6, "--patience", "step", "--no-progress",
        "--no-tensorboard", "--set", "learner.learning_starts=1", "--set", "learner.eval_weeks=1",
    )  # fmt: skip
    assert code == 0
    return out


def test_every_run_plays_episodes_of_the_steps(exp2_steps):
    specs = [json.loads(p.read_text()) for p in (exp2_steps / "runs").glob("*/spec.json")]
    assert specs and all(s["step_minutes"] == 20 and s["episode_steps"] == 6 for s in specs)
    assert all(s["patience"] == "step" for s in specs)
    rows = read_csv(exp2_steps / "results.csv")
    fleet = load_scenario(TINY3).fleet_size
    days = 6 * 20 / (60 * 24)  # an episode of six 20-minute steps
    for row in rows:
        assert int(row["served"]) + int(row["abandoned"]) <= int(row["requests"])
        expected = int(row["served"]) / fleet / days
        assert float(row["trips_per_sav_per_day"]) == pytest.approx(expected)
    requests = {}
    for row in rows:  # every method meets the same clients in the same (seed, episode)
        assert requests.setdefault((row["seed"], row["week"]), row["requests"]) == row["requests"]
    assert "revenue" not in rows[0]  # tiny3 has no fares


def test_the_report_says_what_the_runs_were(exp2_steps):
    report = (exp2_steps / "report.md").read_text()
    line = report.splitlines()[4]
    assert line == (
        'Env: decision steps of 20 minutes; a "week" is one episode of 6 steps; patience step; '
        "reward cost_per_vehicle."
    )
    summary = json.loads((exp2_steps / "summary.json").read_text())
    budget = summary["budget"]
    assert (budget["step_minutes"], budget["episode_steps"], budget["patience"]) == (20, 6, "step")
    assert "revenue ($)" not in report and "profit" not in report
