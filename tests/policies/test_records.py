"""Records grow: runs and checkpoints written by savmarl 0.1.0 still load, play, resume and read
after a KPI is added; an unknown field, or a missing one without a default, is one clear error.

The stored runs are in ``tests/fixtures/v0.1.0`` (its README says how they were written).
"""

from __future__ import annotations

import dataclasses
import json
import math
import pickle
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from savmarl.cli import main
from savmarl.csv_records import read_records
from savmarl.errors import SavmarlError
from savmarl.policies import checkpoint as checkpoint_module
from savmarl.policies import records
from savmarl.policies.checkpoint import load_checkpoint, saved_evaluations, saved_weeks
from savmarl.policies.records import (
    EVAL_COLUMNS,
    FARE_KPIS,
    WEEK_COLUMNS,
    EvalRecord,
    WeekRecord,
    eval_record_class,
    read_evaluations_csv,
    read_weeks_csv,
    week_record_class,
    write_evaluations_csv,
    write_weeks_csv,
)
from savmarl.sim.metrics import CRUISES, EMPTY_KM, KPIS, SUM, Kpi

STORED = Path(__file__).resolve().parents[1] / "fixtures" / "v0.1.0"
COMPLETE = STORED / "complete"
INTERRUPTED = STORED / "interrupted"
# the stored runs' command, with the defaults of the release that made them stated: the
# centralised planner and no validation weeks (`savmarl train dqn` now trains best-dqn)
RUN = ["train", "dqn", "--seed", "1", "--quiet", "--sharing", "centralised",
       "--set", "learner.validation_weeks=0", "--set", "learner.episode_hours=4",
       "--set", "learner.eval_weeks=1", "--set", "learner.eval_every=1",
       "--set", "learner.buffer_size=64", "--set", "learner.learning_starts=2",
       "--set", "learner.hidden=[16]"]  # fmt: skip
"""The command that wrote the stored runs (with ``--weeks``)."""

LATER = (
    Kpi("late_km", float, "km", "A float KPI added after 0.1.0.", slot=EMPTY_KM, run=SUM,
        records=frozenset({"week", "eval"})),
    Kpi("late_legs", int, "legs", "An int KPI added after 0.1.0.", slot=CRUISES, run=SUM,
        records=frozenset({"week", "eval"}), default=-1),
)  # fmt: skip
"""Two KPIs as a later savmarl might add them to both records."""


def _header(path: Path) -> list[str]:
    return path.read_text(encoding="utf-8").splitlines()[0].split(",")


def _copy(run: Path, tmp_path: Path) -> Path:
    out = tmp_path / run.name
    shutil.copytree(run, out)
    return out


@pytest.fixture
def later_records(monkeypatch):
    """The records as they are once `LATER` is declared: every reader and writer sees them."""
    week, evaluation = week_record_class((*KPIS, *LATER)), eval_record_class((*KPIS, *LATER))
    for module in (records, checkpoint_module):
        monkeypatch.setattr(module, "WeekRecord", week)
        monkeypatch.setattr(module, "EvalRecord", evaluation)
    return week, evaluation


def test_the_records_have_the_columns_savmarl_0_1_0_wrote():
    # then the profit model's KPIs, which only the files of a city with fares hold
    assert [f.name for f in dataclasses.fields(WeekRecord)] == [*WEEK_COLUMNS, *FARE_KPIS]
    assert [f.name for f in dataclasses.fields(EvalRecord)] == [*EVAL_COLUMNS, *FARE_KPIS]
    assert _header(COMPLETE / "weeks.csv") == list(WEEK_COLUMNS)
    assert _header(COMPLETE / "evaluation.csv") == list(EVAL_COLUMNS)


def test_the_stored_records_read_and_write_back_byte_for_byte(tmp_path):
    saved = load_checkpoint(COMPLETE / "checkpoint.pt")
    weeks = saved_weeks(COMPLETE / "checkpoint.pt", saved)
    evaluations = saved_evaluations(COMPLETE / "checkpoint.pt", saved)
    assert [r.week for r in weeks] == [0, 1]
    assert [r.after_week for r in evaluations] == [1, 2]
    assert read_weeks_csv(COMPLETE / "weeks.csv") == weeks
    assert read_evaluations_csv(COMPLETE / "evaluation.csv") == evaluations
    write_weeks_csv(tmp_path / "weeks.csv", weeks)
    write_evaluations_csv(tmp_path / "evaluation.csv", evaluations)
    for name in ("weeks.csv", "evaluation.csv"):
        assert (tmp_path / name).read_bytes() == (COMPLETE / name).read_bytes(), name


def test_the_stored_checkpoint_plays_as_a_policy(capsys):
    args = ["simulate", "--policy", "dqn", "--checkpoint", str(COMPLETE / "checkpoint.pt")]
    assert main([*args, "--weeks", "1", "--seed", "2", "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["generated"] == report["served"] + report["abandoned"] + report["still_waiting"]
    assert report["total_cost"] > 0
    assert report["illegal_actions"] == 0


def test_the_stored_complete_run_is_answered_again_and_its_files_kept(tmp_path, capsys):
    out = _copy(COMPLETE, tmp_path)
    assert main([*RUN, "--weeks", "2", "--out", str(out)]) == 0
    assert "trained dqn (centralised) for 2 weeks" in capsys.readouterr().out
    for name in ("weeks.csv", "evaluation.csv"):
        assert (out / name).read_bytes() == (COMPLETE / name).read_bytes(), name


def test_the_stored_interrupted_run_resumes(tmp_path):
    out = _copy(INTERRUPTED, tmp_path)
    assert main([*RUN, "--weeks", "3", "--out", str(out)]) == 0
    weeks = read_weeks_csv(out / "weeks.csv")
    assert [r.week for r in weeks] == [0, 1, 2]
    assert weeks[:2] == read_weeks_csv(INTERRUPTED / "weeks.csv")  # the stored weeks, kept
    assert [r.after_week for r in read_evaluations_csv(out / "evaluation.csv")] == [1, 2, 3]
    saved = load_checkpoint(out / "checkpoint.pt")
    assert saved_weeks(out / "checkpoint.pt", saved) == weeks


def test_a_kpi_added_later_appends_fields_with_defaults(later_records):
    week, evaluation = later_records
    assert [f.name for f in dataclasses.fields(week)] == [*WEEK_COLUMNS, "late_km", "late_legs"]
    assert [f.name for f in dataclasses.fields(evaluation)][-2:] == ["late_km", "late_legs"]
    assert week.KPI_FIELDS[-2:] == ("late_km", "late_legs")


def test_a_kpi_added_later_still_reads_the_stored_run(later_records, tmp_path):
    week, evaluation = later_records
    path = COMPLETE / "checkpoint.pt"
    saved = load_checkpoint(path)  # the structure check lets the missing KPIs through
    weeks = saved_weeks(path, saved)
    evaluations = saved_evaluations(path, saved)
    assert all(isinstance(r, week) for r in weeks) and len(weeks) == 2
    assert all(isinstance(r, evaluation) for r in evaluations) and len(evaluations) == 2
    for r in (*weeks, *evaluations):
        assert math.isnan(r.late_km) and r.late_legs == -1
    # every stored value is kept
    later = ("late_km", "late_legs")
    assert [
        {k: v for k, v in dataclasses.asdict(r).items() if k not in later} for r in weeks
    ] == saved["weeks"]
    assert read_records(COMPLETE / "weeks.csv", week) == weeks
    assert read_records(COMPLETE / "evaluation.csv", evaluation) == evaluations
    # written again, the new columns come after the stored ones
    write_weeks_csv(tmp_path / "weeks.csv", weeks)
    assert _header(tmp_path / "weeks.csv") == [*WEEK_COLUMNS, "late_km", "late_legs"]
    assert read_records(tmp_path / "weeks.csv", week)[0].late_legs == -1


def _damaged(tmp_path: Path, damage) -> Path:
    saved = torch.load(COMPLETE / "checkpoint.pt", map_location="cpu", weights_only=True)
    damage(saved)
    bad = tmp_path / "bad.pt"
    torch.save(saved, bad)
    return bad


@pytest.mark.parametrize(
    ("damage", "message"),
    [
        (lambda s: s["weeks"][1].update(surprise=1.0), r"week 1 has the unknown field 'surprise'"),
        (lambda s: s["weeks"][0].pop("served"), r"week 0 lacks the field 'served'"),
        (lambda s: s["weeks"][0].pop("epsilon"), r"week 0 lacks the field 'epsilon'"),
        (lambda s: s["evaluations"][1].pop("relocations"),
         r"evaluations row 1 lacks the field 'relocations'"),
        (lambda s: s.update(validations=[{**s["evaluations"][0], "late": 1}]),
         r"validations row 0 has the unknown field 'late'"),
        (lambda s: s["weeks"].append([1, 2]), r"week 2 is a list, not a record"),
    ],
    ids=["unknown", "missing KPI", "missing own field", "missing eval KPI", "unknown validation",
         "not a dict"],
)  # fmt: skip
def test_a_stored_record_with_an_unknown_or_a_needed_missing_field_is_one_clear_error(
    tmp_path, damage, message
):
    bad = _damaged(tmp_path, damage)
    with pytest.raises(SavmarlError, match=rf"^checkpoint .*bad\.pt: {message}$"):
        load_checkpoint(bad)


def test_a_stored_record_lacking_a_kpi_without_a_default_is_refused(later_records, tmp_path):
    bad = _damaged(tmp_path, lambda s: s["weeks"][0].pop("wait_cost"))
    with pytest.raises(SavmarlError, match=r"bad\.pt: week 0 lacks the field 'wait_cost'$"):
        load_checkpoint(bad)
    saved = torch.load(COMPLETE / "checkpoint.pt", map_location="cpu", weights_only=True)
    saved["weeks"][0]["late_kmh"] = 1.0  # a KPI this savmarl does not know (a newer one's)
    with pytest.raises(SavmarlError, match=r"x\.pt: week 0 has the unknown field 'late_kmh'$"):
        saved_weeks("x.pt", saved)


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (lambda h: h.replace("loss", "loss,surprise"), r"unknown column 'surprise', expected"),
        (lambda h: h.replace(",served,", ",servd,"), r"unknown column 'servd', expected"),
        (lambda h: h.replace(",loss", ""), r"no column 'loss', a field of WeekRecord without"),
    ],
    ids=["extra column", "renamed column", "missing column"],
)
def test_a_csv_with_an_unknown_or_a_needed_missing_column_is_one_clear_error(
    tmp_path, edit, message
):
    lines = (COMPLETE / "weeks.csv").read_text(encoding="utf-8").splitlines()
    bad = tmp_path / "weeks.csv"
    bad.write_text("\n".join([edit(lines[0]), *lines[1:]]) + "\n", encoding="utf-8")
    with pytest.raises(SavmarlError, match=rf"^{bad}: {message}"):
        read_weeks_csv(bad)


def test_a_csv_with_a_bad_value_names_its_line_and_field(tmp_path):
    lines = (COMPLETE / "weeks.csv").read_text(encoding="utf-8").splitlines()
    bad = tmp_path / "weeks.csv"
    bad.write_text("\n".join([*lines[:2], lines[2].replace(",177,", ",many,")]) + "\n")
    with pytest.raises(SavmarlError, match=r"row 3, column 'requests': got 'many', expected an"):
        read_weeks_csv(bad)


def test_an_int_kpi_added_to_a_record_later_must_declare_its_default():
    late = Kpi("late_count", int, "clients", "Added later.", slot=CRUISES,
               records=frozenset({"week"}))  # fmt: skip
    with pytest.raises(ValueError, match="late_count.*needs a default"):
        week_record_class((*KPIS, late))
    eval_record_class((*KPIS, late))  # the evaluation record does not carry it: no default needed


LATER_SAVMARL = '''
import importlib.util
import sys
from pathlib import Path

import savmarl.vocabulary  # the package, not yet its simulator

path = Path(savmarl.__file__).parent / "sim" / "metrics.py"
source = path.read_text(encoding="utf-8")
end = ')  # fmt: skip\\n"""Every KPI, in the order'
assert source.count(end) == 1, "the end of KPIS moved: update this test"
declaration = """
    Kpi("occupied_cost", float, "$", "Occupied km times the energy cost.",
        derive=energy_cost(OCCUPIED_KM), records=frozenset({"week", "eval"}),
        shown=("occupied-driving cost", "${occupied_cost:,.0f}")),
"""
module = importlib.util.module_from_spec(
    importlib.util.spec_from_loader("savmarl.sim.metrics", loader=None, origin=str(path))
)
sys.modules["savmarl.sim.metrics"] = module
exec(compile(source.replace(end, declaration + end), str(path), "exec"), module.__dict__)

from savmarl.cli import main

sys.exit(main(sys.argv[1:]))
'''
"""``savmarl`` as it is once a KPI is declared: the one declaration, inserted at the end of
`KPIS` (a KPI derived from existing slots needs no kernel edit)."""


def _later_savmarl(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-c", LATER_SAVMARL, *args], capture_output=True, text=True, timeout=300
    )


def test_one_declaration_adds_a_kpi_and_the_stored_runs_resume_and_play(tmp_path):
    out = _copy(INTERRUPTED, tmp_path)
    result = _later_savmarl(*RUN, "--weeks", "3", "--out", str(out))
    assert result.returncode == 0, result.stderr
    weeks = (out / "weeks.csv").read_text(encoding="utf-8").splitlines()
    assert weeks[0] == ",".join([*WEEK_COLUMNS, "occupied_cost"])
    stored = (INTERRUPTED / "weeks.csv").read_text(encoding="utf-8").splitlines()
    assert weeks[1:3] == [f"{line},nan" for line in stored[1:]]  # the stored weeks, kept
    assert float(weeks[3].rsplit(",", 1)[1]) > 0  # the new week has it
    evaluations = (out / "evaluation.csv").read_text(encoding="utf-8").splitlines()
    assert evaluations[0] == ",".join([*EVAL_COLUMNS, "occupied_cost"])
    assert [line.endswith(",nan") for line in evaluations[1:]] == [True, True, False]

    checkpoint = str(COMPLETE / "checkpoint.pt")
    result = _later_savmarl("simulate", "--policy", "dqn", "--checkpoint", checkpoint, "--json")
    assert result.returncode == 0, result.stderr
    report = json.loads(result.stdout)
    assert list(report)[-1] == "occupied_cost" and report["occupied_cost"] > 0


def test_the_records_pickle_as_the_module_defines_them():
    saved = load_checkpoint(COMPLETE / "checkpoint.pt")
    for record in (*saved_weeks("c.pt", saved), *saved_evaluations("c.pt", saved)):
        assert type(record).__module__ == "savmarl.policies.records"
        assert pickle.loads(pickle.dumps(record)) == record  # runs cross process boundaries
