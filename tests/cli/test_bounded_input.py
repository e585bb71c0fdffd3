"""Bad input fails loudly: deep values, out-of-range settings, checkpoints whose own
config, buffers or weeks do not hold, memory bombs, and files that are not plain files.

Each case runs ``savmarl`` in process and must end with one line on stderr and exit 2; the
memory bombs run in a subprocess under an address-space limit, so a regression cannot hurt the
machine.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest
import torch

from tests.commands import in_process, one_line_error
from tests.memory_limit import unblock_later

TINY3 = Path(__file__).resolve().parents[2] / "examples" / "tiny3"
DEEP = "[" * 50_000 + "]" * 50_000


def train_args(folder: Path, *extra: object, weeks: int = 1) -> list[object]:
    """`T`: one week of DQN on tiny3 with the 2 nearest zones."""
    return ["train", "dqn", "--scenario", folder / "tiny3", "--k", "2", "--weeks", weeks,
            "--quiet", "--out", folder / "o", *extra]  # fmt: skip


@pytest.fixture()
def city(tmp_path) -> Path:
    shutil.copytree(TINY3, tmp_path / "tiny3")
    return tmp_path


def simulate_args(folder: Path, checkpoint: Path) -> list[object]:
    return ["simulate", "--scenario", folder / "tiny3", "--policy", "dqn", "--k", "2",
            "--checkpoint", checkpoint, "--weeks", "1"]  # fmt: skip


BOMB = """
import resource, sys
resource.setrlimit(resource.RLIMIT_AS, (3_000_000_000, 3_000_000_000))
from savmarl.cli import main
sys.exit(main(sys.argv[1:]))
"""


def under_memory_limit(*args: object) -> subprocess.CompletedProcess:
    """``savmarl ARGS`` in a subprocess that may map at most 3 GB, stopped after 60 s."""
    return subprocess.run(
        [sys.executable, "-c", BOMB, *map(str, args)], capture_output=True, text=True,
        timeout=60,
    )  # fmt: skip


# 1. values nested 50,000 deep


def test_a_config_file_nested_50000_deep_is_one_line(city, capsys):
    (city / "deep.toml").write_text(f"[learner]\nhidden = {DEEP}\n")
    assert in_process(*train_args(city, "--config", city / "deep.toml")) == 2
    assert "nested" in one_line_error(capsys, "train")


def test_a_set_value_nested_50000_deep_is_one_line(city, capsys):
    assert in_process(*train_args(city, "--set", f"learner.hidden={DEEP}")) == 2
    assert "nested" in one_line_error(capsys, "train")


@pytest.mark.parametrize("command", [("scenario", "validate"), ("bench",)])
def test_a_scenario_toml_nested_50000_deep_is_one_line(command, city, capsys):
    manifest = city / "tiny3" / "scenario.toml"
    manifest.write_text(manifest.read_text() + f"\ndeep = {DEEP}\n")
    extra = ("--weeks", "1") if command == ("bench",) else ()
    scenario = ("--scenario",) if command == ("bench",) else ()
    assert in_process(*command, *scenario, city / "tiny3", *extra) == 2
    assert "scenario.toml" in one_line_error(capsys, command[0])


# 2. --set values range-checked like the flags


@pytest.mark.parametrize(
    "setting",
    [
        "learner.seed=4294967296",
        "learner.buffer_size=99999999999999999999999",
        "learner.batch_size=99999999999999999999999",
        # 12. learner sizes have caps
        "learner.eval_weeks=100000000",
        "learner.hidden=[100000000]",
        "learner.validation_weeks=1000000",
        "learner.hidden=[60000, 60000]",
        "learner.buffer_size=1000000000000",
    ],
)
def test_an_out_of_range_set_value_is_one_line_naming_it(setting, city):
    # in a subprocess under an address-space limit: unchecked, some of these allocate GBs
    result = under_memory_limit(*train_args(city, "--set", setting))
    assert result.returncode == 2, result.stderr
    assert "Traceback" not in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1, result.stderr
    assert setting.partition("=")[0] in result.stderr


def test_the_memory_budget_is_settable(city, capsys, monkeypatch):
    monkeypatch.setenv("SAVMARL_MEMORY_BUDGET", "1MB")
    assert in_process(*train_args(city, "--set", "learner.buffer_size=100000")) == 2
    assert "SAVMARL_MEMORY_BUDGET" in one_line_error(capsys, "train")
    monkeypatch.setenv("SAVMARL_MEMORY_BUDGET", "lots")
    assert in_process(*train_args(city)) == 2
    assert "SAVMARL_MEMORY_BUDGET" in one_line_error(capsys, "train")


# 3, 8. a checkpoint's own config is checked before anything is built


def _edited(trained: Path, folder: Path, name: str, edit) -> Path:
    saved = torch.load(trained / "o" / "checkpoint.pt", weights_only=False)
    edit(saved)
    path = folder / name
    torch.save(saved, path)
    return path


@pytest.mark.parametrize("width", [10**8])
def test_a_checkpoint_declaring_a_huge_network_is_refused_before_building_it(
    width, trained, tmp_path, capsys
):
    path = _edited(trained, tmp_path, "huge.pt", lambda s: s["config"].update(hidden=[width]))
    assert in_process(*simulate_args(trained, path)) == 2
    line = one_line_error(capsys, "simulate")
    assert str(path) in line and "config hidden" in line


def test_a_compressed_checkpoint_is_refused_unread(trained, tmp_path, capsys):
    source = trained / "o" / "checkpoint.pt"
    path = tmp_path / "bomb.pt"
    with zipfile.ZipFile(source) as old, zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as new:
        for member in old.infolist():
            new.writestr(member.filename, old.read(member))
    assert in_process(*simulate_args(trained, path)) == 2
    assert "compressed" in one_line_error(capsys, "simulate")


def test_a_checkpoint_larger_than_the_budget_is_refused_unread(trained, capsys, monkeypatch):
    monkeypatch.setenv("SAVMARL_MEMORY_BUDGET", "100KB")
    big = trained / "o" / "checkpoint.pt"
    assert big.stat().st_size > 10**5
    assert in_process(*simulate_args(trained, big)) == 2
    assert "memory budget" in one_line_error(capsys, "simulate")


# 4. replay-buffer indices


@pytest.mark.parametrize("action", [99, -5])
def test_a_resumed_buffer_with_an_action_out_of_range_is_one_line(
    action, trained, tmp_path, capsys
):
    folder = tmp_path / "run"
    shutil.copytree(trained, folder)

    def edit(saved):
        saved["config"]["weeks"] = 2
        saved["learner"]["buffer"]["actions"][0, 0] = action

    _edited(trained, folder / "o", "checkpoint.pt", edit)
    assert in_process(*train_args(folder, weeks=2)) == 2
    assert "actions" in one_line_error(capsys, "train")


# 15. a checkpoint with more weeks than the run


def test_a_checkpoint_with_more_weeks_than_the_run_is_refused(trained, tmp_path, capsys):
    folder = tmp_path / "run"
    shutil.copytree(trained, folder)
    _edited(trained, folder / "o", "checkpoint.pt", lambda s: s["weeks"].extend(s["weeks"] * 2))
    assert in_process(*train_args(folder)) == 2
    assert "3 finished weeks" in one_line_error(capsys, "train")


def test_a_checkpoint_with_weeks_out_of_order_is_refused(trained, tmp_path, capsys):
    folder = tmp_path / "run"
    shutil.copytree(trained, folder)

    def edit(saved):
        saved["config"]["weeks"] = 3
        saved["weeks"].append(dict(saved["weeks"][0]))

    _edited(trained, folder / "o", "checkpoint.pt", edit)
    assert in_process(*train_args(folder, weeks=3)) == 2
    assert "numbered" in one_line_error(capsys, "train")


# also: a FIFO, a planted os.system, config.json before a refused --k


def test_a_fifo_as_the_checkpoint_is_refused_without_blocking(trained, tmp_path, capsys):
    fifo = tmp_path / "ckpt.pt"
    os.mkfifo(fifo)
    unblock_later(fifo)
    assert in_process(*simulate_args(trained, fifo)) == 2
    assert "not a regular file" in one_line_error(capsys, "simulate")


class _System:
    def __reduce__(self):
        return (os.system, ("true",))


def test_a_planted_os_system_is_reported_as_refused(trained, tmp_path, capsys):
    path = _edited(trained, tmp_path, "planted.pt", lambda s: s.update(payload=_System()))
    assert in_process(*simulate_args(trained, path)) == 2
    line = one_line_error(capsys, "simulate")
    assert "refused: it holds the Python object" in line and "system" in line


def test_a_k_beyond_the_zones_writes_no_config_json(city, capsys):
    args = train_args(city)
    args[args.index("--k") + 1] = "4"
    assert in_process(*args) == 2
    one_line_error(capsys, "train")
    assert not (city / "o" / "config.json").exists()


# 8. under an address-space limit: the check comes before the allocation


def test_under_a_memory_limit_a_huge_checkpoint_network_is_one_line(trained, tmp_path):
    path = _edited(trained, tmp_path, "huge.pt", lambda s: s["config"].update(hidden=[12_000_000]))
    result = under_memory_limit(*simulate_args(trained, path))
    assert result.returncode == 2, result.stderr
    assert "Traceback" not in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1
