"""An experiment's tidy files: ``results.csv`` and ``evaluation.csv``, written and read back.

`collect` gathers the runs' ``weeks.csv`` files into one ``results.csv`` (one row per run and
week, every KPI), `collect_evaluations` their ``evaluation.csv`` files into the experiment's
``evaluation.csv``. `Results` and `Evaluations` read them back as typed records, with the
selections the reports need: a report is computed from these files alone, so it can be redrawn
at any time without rerunning anything.
"""

from __future__ import annotations

import csv
import dataclasses
import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from savmarl.csv_records import read_records
from savmarl.envs.core import EnvConfig
from savmarl.experiments.runs import EVALUATION, WEEKS, Arm, read_done
from savmarl.io import bounded_lines, write_csv_atomic
from savmarl.policies.records import EVAL_COLUMNS as RECORD_EVAL_COLUMNS
from savmarl.policies.records import (
    FARE_KPIS,
    WEEK_COLUMNS,
    EvalRecord,
    WeekRecord,
    read_weeks_csv,
)
from savmarl.scenario import HOURS_PER_WEEK


def grown(record: type, records: type, stored: Sequence[str]) -> type:
    """``record`` with the KPI fields ``records`` (`WeekRecord` or `EvalRecord`) gained after
    its ``stored`` columns were fixed, appended with their defaults: a KPI declared since
    (`savmarl.sim.metrics.KPIS`) reaches the experiments' files and reports, and the files
    written before it still read."""
    later = [
        (f.name, f.type, dataclasses.field(default=f.default, metadata=f.metadata))
        for f in dataclasses.fields(records)
        if f.name not in stored
    ]
    made = dataclasses.make_dataclass(record.__name__, later, bases=(record,), frozen=True)
    made.__module__ = record.__module__  # it replaces ``record`` under the same name
    return made


@dataclass(frozen=True)
class ResultRow:
    """One row of ``results.csv``: one week of one run. ``week`` counts from 1, as the study
    does (``weeks.csv`` counts from 0). The KPIs a week record gained since come last."""

    experiment: str
    scenario: str
    arm: str
    run_id: str
    kind: str
    method: str
    sharing: str
    actions: str
    k: int
    fleet_size: int
    seed: int
    week: int
    reward: float
    """The week's sum of the env's hourly rewards: the reward the learner learns from
    (``paper_reward`` is the study's)."""
    paper_reward: float
    """The week's sum of the study's hourly rewards."""
    total_cost: float
    wait_cost: float
    empty_cost: float
    parking_cost: float
    requests: int
    served: int
    abandoned: int
    served_share: float
    mean_wait_min: float
    empty_km_share: float
    utilisation: float
    trips_per_sav_per_day: float
    epsilon: float
    loss: float


ResultRow = grown(ResultRow, WeekRecord, WEEK_COLUMNS)
COLUMNS = [field.name for field in dataclasses.fields(ResultRow)]
"""The columns of ``results.csv``, those of `ResultRow`. ``week`` counts from 1, as the study
does (``weeks.csv`` counts from 0); ``reward`` is the week's sum of the env's hourly rewards,
the reward the learner learns from, and ``paper_reward`` the study's."""
IDENTITY = COLUMNS[: COLUMNS.index("reward")]
"""The columns that say which run and week a row is."""
KPIS = COLUMNS[len(IDENTITY) :]
"""The columns of the week's figures."""


def with_fares(arms: Sequence[Arm], run_dir: str | os.PathLike) -> bool:
    """Whether any of the arms' runs was on a scenario with fares (its ``done.json`` says so):
    the experiment's files then carry revenue and profit (`FARE_KPIS`)."""
    return any(read_done(arm.spec, run_dir).get("fares", False) for arm in arms)


def written(columns: Sequence[str], fares: bool) -> list[str]:
    """``columns`` less `FARE_KPIS` unless ``fares``."""
    return [name for name in columns if fares or name not in FARE_KPIS]


def has_fare_columns(path: str | os.PathLike) -> bool:
    """Whether the CSV at ``path`` holds the revenue and profit columns (`FARE_KPIS`)."""
    lines = bounded_lines(path, "records")  # a plain file, its header at most 16 MiB
    try:
        header = next(csv.reader(lines), [])
    finally:
        lines.close()
    return any(name in FARE_KPIS for name in header)


def episode_days(env: EnvConfig) -> float:
    """Days an episode (a run's "week") of the env ``env`` spans: 7 for a week of hourly
    steps, ``episode_steps`` steps of ``step_minutes`` where set."""
    if env.episode_steps is None and env.step_minutes == 60:
        return HOURS_PER_WEEK / 24  # the study's week, as it always was computed
    return env.steps_per_episode * env.step_minutes / (60 * 24)


def collect(
    arms: Sequence[Arm], run_dir: str | os.PathLike, path: str | os.PathLike, experiment: str
) -> Path:
    """Write ``results.csv`` at ``path`` from the complete runs of ``arms``, in their order
    (revenue and profit only where a run had fares: `with_fares`)."""
    rows = []
    columns = written(COLUMNS, with_fares(arms, run_dir))
    for arm in arms:
        spec = arm.spec
        done = read_done(spec, run_dir)
        fleet = int(done["fleet_size"])
        days = episode_days(spec.env)
        for record in read_weeks_csv(Path(run_dir) / spec.run_id / WEEKS):
            values = {
                "experiment": experiment,
                "scenario": done["scenario_name"],
                "arm": arm.label,
                "run_id": spec.run_id,
                "kind": spec.kind,
                "method": spec.method,
                "sharing": spec.sharing,
                "actions": spec.actions,
                "k": spec.k,
                "fleet_size": fleet,
                "seed": spec.seed,
                "week": record.week + 1,
                **{name: getattr(record, name) for name in KPIS if hasattr(record, name)},
                "served_share": record.served / record.requests if record.requests else 0.0,
                "trips_per_sav_per_day": record.served / fleet / days,
            }
            rows.append([values[name] for name in columns])
    return write_csv_atomic(path, columns, rows)


@dataclass(frozen=True)
class EvaluationRow:
    """One row of an experiment's ``evaluation.csv``: one evaluation week of one run."""

    experiment: str
    scenario: str
    arm: str
    run_id: str
    kind: str
    method: str
    seed: int
    after_week: int
    eval_week: int
    total_cost: float
    paper_reward: float
    reward: float
    wait_cost: float
    empty_cost: float
    parking_cost: float
    requests: int
    served: int
    abandoned: int
    mean_wait_min: float
    empty_km: float
    empty_km_share: float
    utilisation: float
    relocations: int
    reported: int | None = None
    """1 in the rows of the evaluation its run reports, 0 elsewhere; None in a file written
    before the column, whose runs report their final evaluation. The KPIs an evaluation record
    gained since come after it."""


EvaluationRow = grown(EvaluationRow, EvalRecord, RECORD_EVAL_COLUMNS)
EVAL_COLUMNS = [field.name for field in dataclasses.fields(EvaluationRow)]
"""The columns of an experiment's ``evaluation.csv``, those of `EvaluationRow`."""
EVAL_IDENTITY = EVAL_COLUMNS[: EVAL_COLUMNS.index("after_week")]
EVAL_KPIS = [
    name for name in EVAL_COLUMNS if name in {f.name for f in dataclasses.fields(EvalRecord)}
]
"""The columns copied from the runs' own ``evaluation.csv`` files."""


def collect_evaluations(
    arms: Sequence[Arm], run_dir: str | os.PathLike, path: str | os.PathLike, experiment: str
) -> Path:
    """Write an experiment's ``evaluation.csv`` at ``path`` from its runs' evaluations
    (revenue and profit only where a run had fares: `with_fares`)."""
    rows = []
    columns = written(EVAL_COLUMNS, with_fares(arms, run_dir))
    for arm in arms:
        spec = arm.spec
        done = read_done(spec, run_dir)
        source = Path(run_dir) / spec.run_id / EVALUATION
        if not source.exists():  # a run completed before evaluations were recorded
            continue
        mine = read_records(source, EvalRecord)
        # a run completed before runs named their reported evaluation reports its last
        last = max((record.after_week for record in mine), default=0)
        reported = int(done.get("reported_after_week", last))
        for record in mine:
            values = {
                "experiment": experiment, "scenario": done["scenario_name"],
                "arm": arm.label, "run_id": spec.run_id, "kind": spec.kind,
                "method": spec.method, "seed": spec.seed,
                **{name: getattr(record, name) for name in EVAL_KPIS},
                "reported": int(record.after_week == reported),
            }  # fmt: skip
            rows.append([values[name] for name in columns])
    return write_csv_atomic(path, columns, rows)


class Evaluations:
    """The rows of an experiment's ``evaluation.csv``: the headline numbers."""

    def __init__(self, rows: list[EvaluationRow], fares: bool = False) -> None:
        self.rows = rows
        self.arms = list(dict.fromkeys(row.arm for row in rows))
        self.fares = fares
        """Whether the file holds revenue and profit (its runs had fares)."""

    @classmethod
    def read(cls, path: str | os.PathLike) -> Evaluations:
        """Read an ``evaluation.csv`` written by `collect_evaluations` (none: no rows)."""
        if not Path(path).exists():
            return cls([])
        return cls(read_records(path, EvaluationRow), has_fare_columns(path))

    def reported(self, arm: str, column: str = "total_cost") -> np.ndarray:
        """Per seed (ascending), the column's mean over the weeks of the evaluation each run
        reports: its final one, or the one its validation weeks chose."""
        rows = [row for row in self.rows if row.arm == arm]
        values = []
        for seed in sorted({row.seed for row in rows}):
            mine = [row for row in rows if row.seed == seed]
            if mine[0].reported is not None:
                chosen = [row for row in mine if row.reported == 1]
            else:  # written before the column: the final evaluation
                last = max(row.after_week for row in mine)
                chosen = [row for row in mine if row.after_week == last]
            values.append(np.mean([getattr(row, column) for row in chosen]))
        return np.array(values)

    def weeks(self) -> int:
        """Evaluation weeks per evaluation."""
        return len({row.eval_week for row in self.rows})


class Results:
    """The rows of a ``results.csv``, with the selections the reports need."""

    def __init__(self, rows: list[ResultRow], fares: bool = False) -> None:
        self.rows = rows
        self.arms = list(dict.fromkeys(row.arm for row in rows))
        """Arm labels in the order the experiment listed them."""
        self.fares = fares
        """Whether the file holds revenue and profit (its runs had fares): the reports then
        show them."""

    @classmethod
    def read(cls, path: str | os.PathLike) -> Results:
        """Read a ``results.csv`` written by `collect`."""
        return cls(read_records(path, ResultRow), has_fare_columns(path))

    def of(self, arm: str) -> list[ResultRow]:
        """The rows of one arm."""
        return [row for row in self.rows if row.arm == arm]

    def seeds(self, arm: str) -> list[int]:
        """The arm's seeds, ascending."""
        return sorted({row.seed for row in self.of(arm)})

    def first(self, arm: str, column: str) -> Any:
        """A column's value in the arm's first row (for the columns that do not vary)."""
        return getattr(self.of(arm)[0], column)

    def curves(self, arm: str, column: str = "reward") -> np.ndarray:
        """(seeds, weeks): the column week by week, one row per seed in ascending order."""
        rows = self.of(arm)
        weeks = max(row.week for row in rows)
        seeds = self.seeds(arm)
        array = np.full((len(seeds), weeks), np.nan)
        index = {seed: i for i, seed in enumerate(seeds)}
        for row in rows:
            array[index[row.seed], row.week - 1] = getattr(row, column)
        return array

    def final(self, arm: str, column: str = "reward") -> np.ndarray:
        """The last week's value of each seed."""
        return self.curves(arm, column)[:, -1]

    def tail(self, arm: str, column: str = "reward", weeks: int = 10) -> np.ndarray:
        """Each seed's mean over its last ``weeks`` weeks (all of them if fewer)."""
        return self.curves(arm, column)[:, -weeks:].mean(axis=1)
