"""One line, exit 2: bad numbers, operating-system errors, memory, malformed checkpoints."""

from __future__ import annotations

import errno
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from savmarl.envs.core import EnvConfig
from savmarl.envs.planner import action_table
from savmarl.policies.checkpoint import run_meta, save_checkpoint
from savmarl.policies.config import LearnerConfig
from savmarl.policies.factory import make_learner
from savmarl.scenario import load_scenario
from tests.commands import in_process, one_line_error
from tests.payloads import Payload

TINY3 = Path(__file__).resolve().parents[2] / "examples" / "tiny3"


IMPORT = ("scenario", "import", "--trips", "t.csv", "--zones", "z.csv", "--out", "o")
BAD_NUMBERS = [
    ("simulate", "--weeks", "1e23"),
    ("simulate", "--weeks", "10001"),  # a run keeps every hour: bounded so memory is
    ("simulate", "--seed", "-1"),
    ("simulate", "--seed", str(2**32)),
    ("simulate", "--seed", "1e400"),
    ("simulate", "--k", "0"),
    ("simulate", "--k", "99999999999999999999"),
    ("simulate", "--weeks", "9" * 5000),  # int() refuses this many digits
    ("train", "dqn", "--out", "x", "--weeks", "20000"),
    ("bench", "--weeks", "10001"),
    ("train", "dqn", "--out", "x", "--seed", str(2**40)),
    ("bench", "--weeks", "inf"),
    (*IMPORT, "--fleet-size", "1e23"),
    (*IMPORT, "--fleet-size", "100000000000000000000000"),
    (*IMPORT, "--parking-spaces", "10000000000"),
    (*IMPORT, "--detour-factor", "1e308"),
    (*IMPORT, "--detour-factor", "nan"),
    (*IMPORT, "--parking-fee", "1e400"),
    (*IMPORT, "--energy-cost-per-km", "1e300"),
    (*IMPORT, "--max-wait-min", "inf"),
    (*IMPORT, "--vot-median", "1e300"),
    (*IMPORT, "--vot-sigma", "1e308"),
    (*IMPORT, "--fallback-speed-kmh", "1e308"),
    ("experiment", "fleet-size", "--out", "x", "--fleets", "1e400%"),
    ("experiment", "fleet-size", "--out", "x", "--fleets", "40%,1e400%"),
    ("experiment", "fleet-size", "--out", "x", "--fleets", "0%"),
    ("experiment", "fleet-size", "--out", "x", "--fleets", "100000000000000000000000"),
    ("experiment", "fleet-size", "--out", "x", "--target-wait", "1e308"),
    ("experiment", "fleet-size", "--out", "x", "--target-served", "2"),
    ("experiment", "exp2", "--out", "x", "--weeks", "1e9"),
    ("experiment", "exp1", "--out", "x", "--weeks", "10001"),
    ("experiment", "exp2", "--out", "x", "--seeds", "10000001"),
    ("experiment", "exp2", "--out", "x", "--workers", "1000001"),
]


@pytest.mark.parametrize("args", BAD_NUMBERS, ids=lambda args: " ".join(args[-2:])[:40])
def test_every_numeric_option_has_a_finite_range(args, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert in_process(*args) == 2
    line = one_line_error(capsys, args[0])
    assert "expected" in line and "--help" in line


@pytest.mark.parametrize(
    "args",
    [
        ("train", "dqn", "--weeks", "1", "--quiet", "--out", "/dev/null/x"),
        ("scenario", "plot", "atlanta21", "--out", "/dev/null/x.png"),
        ("experiment", "exp2", "--quick", "--no-progress", "--out", "/dev/null/x"),
    ],
)
def test_a_path_through_a_file_is_one_line(args, capsys):
    assert in_process(*args) == 2
    line = one_line_error(capsys, args[0])
    assert "/dev/null/x" in line and "ENOTDIR" in line


@pytest.mark.parametrize("code", [errno.ENOSPC, errno.EROFS, errno.EACCES, errno.EDQUOT])
def test_a_write_the_system_refuses_is_one_line_naming_the_file(
    code, capsys, tmp_path, monkeypatch
):
    # a full disk, a read-only folder, no permission (as root, chmod cannot show these)
    def refuse(source, target) -> None:
        raise OSError(code, os.strerror(code), str(target))

    monkeypatch.setattr(os, "replace", refuse)
    out = tmp_path / "map.png"
    assert in_process("scenario", "plot", TINY3, "--out", out) == 2
    line = one_line_error(capsys, "scenario")
    assert str(out) in line and errno.errorcode[code] in line
    assert list(tmp_path.iterdir()) == []  # the temporary file went with the failed write


def test_running_out_of_memory_is_one_line(capsys, monkeypatch):
    import savmarl.cli.simulate as simulate

    def exhausted(*args, **kwargs):
        raise MemoryError

    monkeypatch.setattr(simulate, "load_scenario", exhausted)
    assert in_process("simulate") == 2
    assert "out of memory" in one_line_error(capsys, "simulate")


def test_a_folder_given_as_the_plot_file_is_one_line(capsys, tmp_path):
    assert in_process("scenario", "plot", TINY3, "--out", tmp_path) == 2
    assert "this is a folder" in one_line_error(capsys, "scenario")
    assert list(tmp_path.iterdir()) == []


def test_a_demand_beyond_the_limit_is_one_line_naming_the_file(capsys, tmp_path):
    folder = Path(shutil.copytree(TINY3, tmp_path / "city"))
    demand = folder / "demand.csv"
    demand.write_text(demand.read_text().replace("*, 1, 2, 0.5", "*, 1, 2, 1e20"))
    for command in (("scenario", "validate", folder), ("simulate", "--scenario", folder)):
        assert in_process(*command) == 2
        line = one_line_error(capsys, command[0])
        assert "demand.csv" in line and "trips_per_hour" in line


# ------------------------------------------------------------------------- checkpoints


@pytest.fixture(scope="module")
def atlanta_checkpoint(tmp_path_factory) -> Path:
    """An untrained DQN checkpoint that fits atlanta21 with the 4 nearest zones."""
    scenario = load_scenario("atlanta21")
    n, width = action_table(scenario, "nearest", 4).shape
    config = LearnerConfig(weeks=1)
    path = tmp_path_factory.mktemp("ckpt") / "dqn.pt"
    save_checkpoint(
        path, config, run_meta(scenario, EnvConfig()), make_learner(n, width, config), []
    )
    return path


def _variant(source: Path, folder: Path, damage: str) -> Path:
    path = folder / f"{damage.replace(' ', '-')}.pt"
    if damage == "truncated":
        path.write_bytes(source.read_bytes()[:200])
        return path
    if damage == "empty":
        path.write_bytes(b"")
        return path
    saved = torch.load(source, weights_only=False)
    network = saved["learner"]["network"]
    first = next(iter(network))
    if damage == "missing key":
        del saved["n_zones"]
    elif damage == "wrong shape":
        network[first] = torch.zeros(2, 2)
    elif damage == "nan weights":
        network[first] = torch.full_like(network[first], float("nan"))
    elif damage == "payload":
        saved["payload"] = Payload(folder / "marker")
    torch.save(saved, path)
    return path


@pytest.mark.parametrize(
    "damage", ["missing key", "wrong shape", "nan weights", "payload", "truncated", "empty"]
)
def test_a_malformed_checkpoint_is_one_line_naming_it(damage, atlanta_checkpoint, capsys, tmp_path):
    bad = _variant(atlanta_checkpoint, tmp_path, damage)
    assert in_process("simulate", "--policy", "dqn", "--checkpoint", bad) == 2
    assert str(bad) in one_line_error(capsys, "simulate")
    assert not (tmp_path / "marker").exists()


def test_a_folder_as_the_checkpoint_is_one_line(capsys, tmp_path):
    assert in_process("simulate", "--policy", "dqn", "--checkpoint", tmp_path) == 2
    assert "a folder" in one_line_error(capsys, "simulate")


def test_the_good_checkpoint_runs(atlanta_checkpoint, capsys):
    assert in_process("simulate", "--policy", "dqn", "--checkpoint", atlanta_checkpoint) == 0


def test_in_a_subprocess_a_planted_checkpoint_is_one_line_and_runs_nothing(
    atlanta_checkpoint, tmp_path
):
    bad = _variant(atlanta_checkpoint, tmp_path, "payload")
    result = subprocess.run(
        [sys.executable, "-m", "savmarl.cli", "simulate", "--policy", "dqn", "--checkpoint",
         str(bad)],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert result.returncode == 2
    assert "Traceback" not in result.stderr and len(result.stderr.strip().splitlines()) == 1
    assert "refused" in result.stderr
    assert not (tmp_path / "marker").exists()
