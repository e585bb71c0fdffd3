"""``savmarl experiment benchmark``: every learner and baseline against stay, the oracle and
the bound, on held-out episodes."""

from __future__ import annotations

import csv
import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from savmarl.experiments import benchmark
from savmarl.experiments.benchmark import COLUMNS, Args, learner_choice, plan, shares
from savmarl.policies.algorithms import ALGORITHMS
from savmarl.policies.seeds import evaluation_seed
from tests.commands import in_process, one_line_error

CITY = "nyc_brooklyn"
POLICIES = "stay,oracle,equal_distribution"
COMMAND = ["experiment", "benchmark", "--scenarios", CITY, "--seeds", 2, "--weeks", 1,
           "--algorithms", "dqn", "--policies", POLICIES, "--no-progress"]  # fmt: skip


def _read(path: Path) -> list[dict[str, str]]:
    with open(path, newline="") as handle:
        return list(csv.DictReader(handle))


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    out = tmp_path_factory.mktemp("benchmark")
    assert in_process(*COMMAND, "--out", out) == 0
    return out


def _held_out(run_dir: Path) -> dict[str, dict[int, float]]:
    """Each method's profit per held-out episode, read from the run folders themselves: a
    learner's run of seed s on episode s, a baseline's one run on every episode."""
    found: dict[str, dict[int, float]] = {}
    for folder in run_dir.iterdir():
        spec = json.loads((folder / "spec.json").read_text())
        done = json.loads((folder / "done.json").read_text())
        for row in _read(folder / "evaluation.csv"):
            if int(row["after_week"]) != done["reported_after_week"]:
                continue
            episode = int(row["eval_week"])
            if spec["kind"] == "train" and episode != spec["seed"]:
                continue
            found.setdefault(spec["method"], {})[episode] = float(row["profit"])
    return found


def test_the_table_has_every_policy_and_its_shares_come_from_the_runs(tiny):
    rows = _read(tiny / "results.csv")
    assert tuple(rows[0]) == COLUMNS
    by_policy = {row["policy"]: row for row in rows}
    assert set(by_policy) == {"stay", "oracle", "equal_distribution", "dqn", "bound"}
    assert {row["objective"] for row in rows} == {"profit"}  # RL4AMOD's protocol
    assert by_policy["dqn"]["kind"] == "learner" and by_policy["oracle"]["kind"] == "reference"
    held = _held_out(tiny / "runs")
    assert set(held) == {"stay", "oracle", "equal_distribution", "dqn"}
    bound = {int(r["seed"]): float(r["value"]) for r in _read(tiny / "episodes.csv")
             if r["policy"] == "bound"}  # fmt: skip
    assert set(bound) == {0, 1}
    profit = {m: np.array([v[0], v[1]]) for m, v in held.items()}
    reference = max(("oracle",), key=lambda p: profit[p].mean())
    assert by_policy["stay"]["reference"] == reference
    for method, value in profit.items():
        row = by_policy[method]
        # no policy earns more than the bound of the very clients it met
        assert (value <= np.array([bound[0], bound[1]]) + 1e-6).all(), method
        expected = {
            "value": value,
            "pct_of_stay": 100 * value / profit["stay"],
            "pct_of_oracle": 100 * value / profit[reference],
            "pct_of_bound": 100 * value / np.array([bound[0], bound[1]]),
            "gain_over_stay": value - profit["stay"],
        }
        for column, per_seed in expected.items():
            assert float(row[f"{column}_mean"]) == pytest.approx(per_seed.mean()), (method, column)
    # the runs differ: the shares are the runs' own, not a constant
    assert profit["oracle"].mean() != pytest.approx(profit["stay"].mean())
    report = (tiny / "report.md").read_text()
    assert f"| {CITY} | profit | oracle | reference, the oracle |" in report
    assert (tiny / "benchmark.png").read_bytes()[:4] == b"\x89PNG"


def test_every_held_out_episode_is_an_evaluation_seed_no_training_week_uses(tiny):
    episodes = _read(tiny / "episodes.csv")
    assert {int(r["env_seed"]) for r in episodes} == {evaluation_seed(0), evaluation_seed(1)}
    assert {int(r["seed"]) for r in episodes} == {0, 1}


def test_a_rerun_reuses_every_run_and_bound_and_a_changed_budget_trains_again(tiny):
    runs = tiny / "runs"
    stamps = {p: p.stat().st_mtime_ns for p in [*runs.glob("*/done.json"),
                                                 *(tiny / "bounds").glob("*.json")]}  # fmt: skip
    table = (tiny / "results.csv").read_bytes()
    # an interrupted run: one run's folder lost, as if killed before it was done
    lost = next(p for p in runs.iterdir() if p.name.startswith("equal_distribution"))
    (lost / "done.json").unlink()
    assert in_process(*COMMAND, "--out", tiny) == 0
    assert (lost / "done.json").exists()
    kept = {p: p.stat().st_mtime_ns for p in stamps if p.parent != lost}
    assert kept == {p: s for p, s in stamps.items() if p.parent != lost}
    assert (tiny / "results.csv").read_bytes() == table
    before = set(runs.iterdir())
    assert in_process(*[str(c) for c in COMMAND][:-1], "--weeks", 2, "--out", tiny,
                      "--no-progress") == 0  # fmt: skip
    new = set(runs.iterdir()) - before
    assert {p.name.split("-")[0] for p in new} == {"dqn"}  # the learners, never the baselines


def test_shares_are_paired_by_seed_under_both_objectives():
    values = {"stay": np.array([100.0, 200.0]), "a": np.array([90.0, 150.0]),
              "flow_oracle": np.array([80.0, 100.0])}  # fmt: skip
    bound = np.array([50.0, 50.0])
    cost = shares(values, "cost", bound, ["flow_oracle"])
    a = cost["policies"]["a"]
    # seed by seed: (100 - 90) / (100 - 80) = 50%, (200 - 150) / (200 - 100) = 50%
    assert a["of_oracle"]["mean"] == pytest.approx(50.0)
    assert a["of_stay"]["mean"] == pytest.approx((90.0 + 75.0) / 2)
    assert a["of_bound"]["mean"] == pytest.approx((10 / 50 + 50 / 150) / 2 * 100)
    assert a["gain"]["mean"] == pytest.approx(30.0)
    profit = shares(values, "profit", -bound, ["flow_oracle"])
    assert profit["reference"] == "flow_oracle"
    assert profit["policies"]["a"]["of_oracle"]["mean"] == pytest.approx((112.5 + 150.0) / 2)
    assert profit["policies"]["bound"]["of_bound"]["mean"] == pytest.approx(100.0)


def test_learners_take_a_decision_and_network_their_entry_learns(monkeypatch):
    from savmarl.envs.core import EnvConfig

    graph_only = dataclasses.replace(
        ALGORITHMS["ppo"], decisions=("rebalance",), networks=("graph",)
    )
    monkeypatch.setattr(benchmark, "ALGORITHMS", {"ppo": graph_only, "dqn": ALGORITHMS["dqn"]})
    assert learner_choice("ppo", EnvConfig())[:2] == ("rebalance", "graph")
    assert learner_choice("dqn", EnvConfig())[:2] == ("destination", "mlp")
    args = Args(out="unused", scenarios=(CITY,), seeds=2, weeks=1, algorithms=("ppo", "dqn"),
                policies=("stay", "oracle"))  # fmt: skip
    learners = {e.policy: e for e in plan(args) if e.kind == "learner"}
    ppo = learners["ppo"].specs[0]
    assert ppo.env.decision == "rebalance" and dict(ppo.learner)["network"] == "graph"
    assert "network" not in dict(learners["dqn"].specs[0].learner)
    assert [s.seed for s in learners["dqn"].specs] == [0, 1]


def test_learners_train_from_their_shipped_best_configuration():
    # best-dqn ships shared zone agents, best-sac its network and reward scale; ppo has none
    args = Args(out="unused", scenarios=(CITY,), seeds=1, weeks=1,
                algorithms=("dqn", "sac", "ppo"), policies=("stay", "oracle"))  # fmt: skip
    specs = {e.policy: e.specs[0] for e in plan(args) if e.kind == "learner"}
    assert specs["dqn"].sharing == "shared" and specs["ppo"].sharing == "centralised"
    sac = dict(specs["sac"].learner)
    assert sac["hidden"] == (32, 32) and sac["reward_scale"] == 0.001
    assert "hidden" not in dict(specs["ppo"].learner)


def test_config_and_set_go_over_the_best_configuration_env_included(monkeypatch, tmp_path):
    from savmarl.policies import settings

    best = tmp_path / "best-sac.toml"
    best.write_text(
        '[learner]\nhidden = [16]\nreward_scale = 0.001\n[env]\nobservation = "forecast"\n'
    )
    monkeypatch.setattr(settings, "best_config", lambda algorithm: str(best))

    def sac_spec(**options):
        args = Args(out="unused", scenarios=(CITY,), seeds=1, weeks=1, algorithms=("sac",),
                    policies=("stay", "oracle"), **options)  # fmt: skip
        return next(e.specs[0] for e in plan(args) if e.kind == "learner")

    shipped = sac_spec()
    assert shipped.env.observation == "forecast"
    assert dict(shipped.learner)["hidden"] == (16,)
    assert dict(shipped.learner)["eval_every"] == 1  # once, after the last episode
    assert dict(sac_spec(set=("learner.eval_every=5",)).learner)["eval_every"] == 5
    given = sac_spec(set=("learner.reward_scale=1", "env.observation=extended"))
    assert given.env.observation == "extended"
    assert dict(given.learner)["reward_scale"] == 1 and dict(given.learner)["hidden"] == (16,)


@pytest.mark.parametrize(
    ("options", "field"),
    [
        (["--set", "learner.no_such_field=1"], "no_such_field"),
        (["--set", "learner.eval_weeks=2"], "learner.eval_weeks"),
        (["--policies", "stay,equal_distribution"], "policies"),
        (["--scenarios", "atlanta99"], "--scenarios"),
        (["--seeds", "0"], "--seeds"),
    ],
)
def test_a_bad_option_is_one_line(capsys, tmp_path, options, field):
    code = in_process("experiment", "benchmark", "--out", tmp_path, *options)
    assert code == 2
    assert field in one_line_error(capsys, "experiment")
