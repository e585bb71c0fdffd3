"""``savmarl tune`` as safe as ``train``: a damaged ``study.db``, a full disk, a
study of another algorithm in ``--out`` and an edited scenario folder are each one line and
exit 2, before any trial runs."""

from __future__ import annotations

import shutil
import sqlite3
from pathlib import Path

import pytest

from tests.commands import in_process, one_line_error

optuna = pytest.importorskip("optuna")
sqlalchemy = pytest.importorskip("sqlalchemy")

TINY3 = Path(__file__).resolve().parents[2] / "examples" / "tiny3"


@pytest.fixture()
def folder(tmp_path) -> Path:
    shutil.copytree(TINY3, tmp_path / "tiny3")
    (tmp_path / "study").mkdir()
    return tmp_path


def tune_args(folder: Path, algorithm: str = "dqn") -> list[object]:
    return ["tune", algorithm, "--scenario", folder / "tiny3", "--k", "2", "--trials", "1",
            "--weeks", "1", "--eval-every", "1", "--eval-weeks", "1", "--out",
            folder / "study"]  # fmt: skip


def _damage(study: Path, damage: str) -> None:
    path = study / "study.db"
    if damage == "random bytes":
        path.write_bytes(bytes(range(256)) * 40)
    elif damage == "text":
        path.write_text("these are my notes, not a database\n" * 10)
    elif damage == "folder":
        path.mkdir()
    elif damage == "truncated":
        optuna.create_study(storage=f"sqlite:///{path}", study_name="savmarl-dqn")
        data = path.read_bytes()
        path.write_bytes(data[: len(data) // 3])


@pytest.mark.parametrize("damage", ["random bytes", "text", "folder", "truncated"])
def test_a_damaged_study_file_is_one_line_naming_it(damage, folder, capsys):
    _damage(folder / "study", damage)
    assert in_process(*tune_args(folder)) == 2
    assert "study.db" in one_line_error(capsys, "tune")


def _full_disk(*args, **kwargs):
    raise sqlalchemy.exc.OperationalError(
        "INSERT INTO trials", {}, sqlite3.OperationalError("database or disk is full")
    )


@pytest.mark.parametrize("when", ["start", "middle"])
def test_a_full_disk_during_tune_is_one_line(when, folder, capsys, monkeypatch):
    import savmarl.experiments.tune as tune

    if when == "start":
        monkeypatch.setattr(optuna, "create_study", _full_disk)
    else:
        monkeypatch.setattr(tune, "run_trials", _full_disk)
    assert in_process(*tune_args(folder)) == 2
    line = one_line_error(capsys, "tune")
    assert "study.db" in line and "disk is full" in line


def test_tuning_another_algorithm_into_a_study_folder_is_refused_first(folder, capsys):
    url = f"sqlite:///{folder / 'study' / 'study.db'}"
    optuna.create_study(storage=url, study_name="savmarl-dqn")
    assert in_process(*tune_args(folder, "ppo")) == 2
    assert "dqn" in one_line_error(capsys, "tune")
    assert not (folder / "study" / "trials").exists()


def test_a_study_on_an_edited_scenario_folder_is_refused(folder, capsys, monkeypatch):
    import savmarl.experiments.tune as tune

    monkeypatch.setattr(tune, "run_trials", lambda *args: 0)  # the study only, no training
    monkeypatch.setattr(tune, "write_outputs", lambda *args: folder / "best.toml")
    assert in_process(*tune_args(folder)) == 0
    capsys.readouterr()
    zones = folder / "tiny3" / "zones.csv"
    zones.write_text(zones.read_text().replace("1.00,", "1.50,", 1))
    assert in_process(*tune_args(folder)) == 2
    assert "scenario_sha256" in one_line_error(capsys, "tune")


def test_a_set_value_nested_50000_deep_is_one_line(folder, capsys):
    deep = "[" * 50_000 + "]" * 50_000
    assert in_process(*tune_args(folder), "--set", f"hidden={deep}") == 2
    assert "nested" in one_line_error(capsys, "tune")
