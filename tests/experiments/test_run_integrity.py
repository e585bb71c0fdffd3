"""Runs follow their scenario's content; start-up removes only savmarl's dead temporary files;
pool workers die with their parent; one training per folder."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from savmarl.cli import main
from savmarl.envs.core import EnvConfig
from savmarl.errors import ConfigError, SavmarlError
from savmarl.experiments.common import ExperimentArgs, prepare
from savmarl.experiments.fleet_size import resolve_fleets
from savmarl.experiments.runs import RunSpec, execute
from savmarl.io import atomic_output, locked_folder
from savmarl.policies.records import read_weeks_csv

K2 = EnvConfig(k=2)  # tiny3 has 3 zones
TINY3 = Path(__file__).resolve().parents[2] / "examples" / "tiny3"


def _city(tmp_path: Path) -> Path:
    return Path(shutil.copytree(TINY3, tmp_path / "city"))


def _triple_demand(folder: Path) -> None:
    demand = folder / "demand.csv"
    lines = []
    for line in demand.read_text().splitlines():
        parts = line.split(",")
        if line.startswith(("*", *"0123456789")) and len(parts) == 4:
            parts[3] = f" {float(parts[3]) * 3}"
        lines.append(",".join(parts))
    demand.write_text("\n".join(lines) + "\n")


def test_a_built_in_scenario_s_run_id_follows_its_content(monkeypatch):
    from savmarl.experiments import runs
    from savmarl.scenario import get_builtin

    spec = RunSpec("train", "dqn", seed=3, weeks=10)
    atlanta21 = get_builtin("atlanta21")
    assert spec.scenario_sha256 == atlanta21.content_digest()
    recalibrated = atlanta21.replace(energy_cost_per_km=0.12)
    monkeypatch.setattr(runs, "get_builtin", lambda name: recalibrated)
    again = RunSpec("train", "dqn", seed=3, weeks=10)
    assert again.scenario == spec.scenario and again.run_id != spec.run_id


def test_an_edited_scenario_folder_gives_a_new_run_and_fresh_results(tmp_path):
    city = _city(tmp_path)
    before = RunSpec("baseline", "stay", seed=1, weeks=1, scenario=str(city), env=K2)
    first = read_weeks_csv(execute(before, tmp_path / "runs") / "weeks.csv")
    _triple_demand(city)
    after = RunSpec("baseline", "stay", seed=1, weeks=1, scenario=str(city), env=K2)
    assert after.scenario == before.scenario  # the same path ...
    assert after.run_id != before.run_id  # ... is another scenario now
    second = read_weeks_csv(execute(after, tmp_path / "runs") / "weeks.csv")
    assert second[0].requests > 2 * first[0].requests
    done = json.loads((tmp_path / "runs" / after.run_id / "done.json").read_text())
    assert done["spec"]["scenario_sha256"] == after.scenario_sha256


def test_a_scenario_edited_after_its_run_was_planned_is_refused(tmp_path):
    city = _city(tmp_path)
    spec = RunSpec("baseline", "stay", seed=1, weeks=1, scenario=str(city), env=K2)
    _triple_demand(city)
    with pytest.raises(SavmarlError, match="its content changed after run"):
        execute(spec, tmp_path / "runs")
    assert not (tmp_path / "runs" / spec.run_id / "spec.json").exists()


def _dead_pid() -> int:
    child = subprocess.Popen([sys.executable, "-c", "pass"])
    child.wait()
    return child.pid


def test_experiment_start_up_removes_only_dead_savmarl_temporary_files(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    user = out / ".draft.tmp"  # a user's own file
    user.write_text("mine")
    dead = out / f".results.csv.savmarl-{_dead_pid()}-x1y2z3.tmp"  # a killed experiment's
    dead.write_text("half")
    args = ExperimentArgs(out=str(out), scenario=str(TINY3))
    # another experiment writes its report through a temporary file at this very moment
    with atomic_output(out / "report.md") as writing:
        writing.write_text("report")
        prepare(args)
        assert writing.exists()
    assert (out / "report.md").read_text() == "report"
    assert user.read_text() == "mine"
    assert not dead.exists()


def test_a_killed_writers_temporary_file_in_a_run_folder_is_cleared(tmp_path):
    spec = RunSpec("baseline", "stay", seed=2, weeks=1)
    folder = tmp_path / spec.run_id
    folder.mkdir()
    left = folder / f".weeks.csv.savmarl-{_dead_pid()}-abcdef.tmp"
    left.write_text("half")
    execute(spec, tmp_path)
    assert not left.exists() and (folder / "done.json").exists()


def test_an_infinite_fleet_share_is_a_config_error():
    with pytest.raises(ConfigError, match="fleets"):
        resolve_fleets(("1e400%",), 100, 1000)


# ------------------------------------------------------------------------------ pool workers
POOL_PARENT = """
import concurrent.futures, multiprocessing, os, sys, time
from savmarl.experiments.backends import setup_pool_worker
if __name__ == "__main__":
    pool = concurrent.futures.ProcessPoolExecutor(
        max_workers=1, mp_context=multiprocessing.get_context("spawn"),
        initializer=setup_pool_worker,
    )
    print(pool.submit(os.getpid).result(), flush=True)
    pool.submit(time.sleep, 3600)  # a run that outlives the parent
    time.sleep(3600)
"""


def _alive(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as handle:
            return handle.read().rsplit(")", 1)[1].split()[0] != "Z"  # a zombie has exited
    except FileNotFoundError:
        return False


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="needs /proc")
def test_pool_workers_exit_when_their_parent_is_killed(tmp_path):
    parent = subprocess.Popen(
        [sys.executable, "-c", POOL_PARENT], stdout=subprocess.PIPE, text=True, cwd=tmp_path
    )
    worker = int(parent.stdout.readline())
    assert _alive(worker)
    os.kill(parent.pid, signal.SIGKILL)
    parent.wait()
    deadline = time.monotonic() + 60  # a bound on the wait, not a timing being tested
    while _alive(worker) and time.monotonic() < deadline:
        time.sleep(0.1)
    alive = _alive(worker)
    if alive:
        os.kill(worker, signal.SIGKILL)
    assert not alive, "the pool worker outlived its SIGKILLed parent"


# ------------------------------------------------------------------------------ train --out
def _train(out: Path, city: Path, *extra: str) -> int:
    args = ["train", "dqn", "--scenario", str(city), "--weeks", "1", "--k", "2", "--quiet"]
    try:
        return main([*args, "--out", str(out), *extra])
    except SystemExit as stop:
        return stop.code


def test_a_second_training_on_one_folder_is_refused_while_the_first_runs(tmp_path, capsys):
    city, out = _city(tmp_path), tmp_path / "out"
    out.mkdir()
    holder = subprocess.Popen(
        [sys.executable, "-c",
         "import sys; from savmarl.io import locked_folder\n"
         f"with locked_folder({str(out)!r}):\n    print('held', flush=True); sys.stdin.read()"],
        stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True,
    )  # fmt: skip
    try:
        assert holder.stdout.readline() == "held\n"  # as a training running in another process
        assert _train(out, city, "--seed", "4") == 2
        assert "another savmarl train is using this folder" in capsys.readouterr().err
        assert not (out / "config.json").exists() and not (out / "checkpoint.pt").exists()
    finally:
        holder.stdin.close()
        holder.wait()
    assert _train(out, city, "--seed", "4") == 0  # the lock went with its holder


def test_a_refused_resume_leaves_config_json_as_it_was(tmp_path, capsys):
    city, out = _city(tmp_path), tmp_path / "out"
    assert _train(out, city) == 0
    config = (out / "config.json").read_bytes()
    checkpoint = (out / "checkpoint.pt").read_bytes()
    assert _train(out, city, "--seed", "9") == 2  # another run's options
    assert "seed (resuming" in capsys.readouterr().err
    _triple_demand(city)
    assert _train(out, city) == 2  # the same options on other content
    assert "made on other scenario content" in capsys.readouterr().err
    assert (out / "config.json").read_bytes() == config
    assert (out / "checkpoint.pt").read_bytes() == checkpoint
    with locked_folder(out, wait=False):  # and nothing holds the folder any more
        pass
