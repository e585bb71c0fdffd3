"""The records of a training run: its weeks, its evaluations, and the CSVs they are written to.

A record's KPI fields come from the KPI declarations (`savmarl.sim.metrics.KPIS`, each KPI
naming the records that carry it); its own fields (the week, the reward, DQN's epsilon...) are
declared here. Records grow: the columns savmarl 0.1.0 wrote keep their order (`WEEK_COLUMNS`,
`EVAL_COLUMNS`) and a KPI added since is appended with a default, so that the checkpoints and
CSVs written before it still read (`from_stored`, `read_weeks_csv`).
"""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from savmarl.csv_records import read_records
from savmarl.errors import SavmarlError
from savmarl.io import write_csv_atomic
from savmarl.policies.config import LearnerConfig
from savmarl.sim import EpisodeSummary
from savmarl.sim.metrics import EVAL, KPIS, REPORT, WEEK, Kpi, kpis_of, made_in, stored_order

WEEK_COLUMNS = (
    "week", "reward", "paper_reward", "total_cost", "wait_cost", "empty_cost", "parking_cost",
    "requests", "served", "abandoned", "mean_wait_min", "empty_km_share", "utilisation",
    "epsilon", "loss",
)  # fmt: skip
"""The week record's fields as savmarl 0.1.0 wrote them (``weeks.csv``'s columns), in order.
Never reorder them: KPIs added to the week record since come after them."""
EVAL_COLUMNS = (
    "after_week", "eval_week", "total_cost", "paper_reward", "reward", "wait_cost",
    "empty_cost", "parking_cost", "requests", "served", "abandoned", "mean_wait_min",
    "empty_km", "empty_km_share", "utilisation", "relocations",
)  # fmt: skip
"""The evaluation record's fields as savmarl 0.1.0 wrote them (``evaluation.csv``'s columns),
in order; KPIs added to the evaluation record since come after them."""

_WEEK_OWN = {
    "week": (int, "Index of the training week (episode), from 0."),
    "reward": (float, "Sum of the env's hourly rewards over the week."),
    "epsilon": (float, "DQN's exploration rate at the week's end (nan for REINFORCE)."),
    "loss": (float, "The last update's loss (nan before the first update)."),
}
_EVAL_OWN = {
    "after_week": (int, "Training weeks done when it was evaluated (a baseline's: its run's "
                        "weeks)."),
    "eval_week": (int, "Index of the evaluation week, 0..eval_weeks-1; its env seed is "
                       "`evaluation_seed`."),
    "reward": (float, "The week's sum of the env's hourly rewards (what the learner learns "
                      "from)."),
}  # fmt: skip


FARE_KPIS = ("empty_vehicle_hours", "revenue", "vehicle_time_cost", "profit")
"""The KPIs of the fares and profit model (vehicle time, its cost, fares and profit). The
records and reports carry them (`carried_kpis`); a run's files and reports show them only
where its scenario has fares (`has_fares`), so that those of a city without fares read as
they always did. A file or checkpoint without them reads them back as 0 (no fares)."""


def carried_kpis(kpis: Sequence[Kpi] = KPIS) -> tuple[Kpi, ...]:
    """``kpis`` with those of `FARE_KPIS` carried by the week and evaluation records and the
    reports besides wherever they are declared (0 where a record was stored without them)."""
    extra = frozenset({WEEK, EVAL, REPORT})
    return tuple(
        dataclasses.replace(kpi, records=kpi.records | extra, default=0.0)
        if kpi.name in FARE_KPIS
        else kpi
        for kpi in kpis
    )


def _kind(annotation: Any) -> type:
    # the fields' annotations are the strings "int" and "float"
    return int if annotation in (int, "int") else float


class _Record:
    """What both records add to their fields: their KPI names and the reading of stored ones."""

    __slots__ = ()
    RECORD = ""
    """The record's name among `savmarl.sim.metrics.RECORDS`."""
    KPI_FIELDS: tuple[str, ...] = ()
    """Its fields that are KPIs (a summary's values), in order."""

    @classmethod
    def stored_problem(cls, names: Sequence[str]) -> str | None:
        """What keeps a stored record with the fields ``names`` from being read: a field this
        record does not have, or one it needs (no default) that is absent; None if it reads."""
        known = {f.name: f for f in dataclasses.fields(cls)}
        for name in names:
            if name not in known:
                return f"has the unknown field {name!r}"
        for name, f in known.items():
            if name not in names and f.default is dataclasses.MISSING:
                return f"lacks the field {name!r}"
        return None

    @classmethod
    def from_stored(cls, values: Mapping[str, Any], where: str) -> Any:
        """The record a checkpoint or CSV stored; a field it lacks takes its default (a KPI
        added since), an unknown or a needed missing field is a `SavmarlError` starting with
        ``where``."""
        problem = cls.stored_problem(list(values))
        if problem is not None:
            raise SavmarlError(f"{where} {problem}")
        return cls(**values)


def _record_class(
    name: str,
    doc: str,
    record: str,
    own: Mapping[str, tuple[type, str]],
    stored: Sequence[str],
    kpis: Sequence[Kpi],
    methods: Mapping[str, Any],
) -> type:
    carried = {k.summary_name: k for k in kpis_of(record, kpis)}
    for column in stored:  # the stored layout is the declarations', checked at import
        if column not in own and column not in carried:
            raise ValueError(f"{name}: stored field {column!r} is neither its own nor a KPI "
                             f"declared for the {record!r} record")  # fmt: skip
    fields = []
    for column in stored_order([*own, *carried], stored):
        if column in own:
            kind, text = own[column]
            fields.append((column, kind.__name__, dataclasses.field(metadata={"doc": text})))
            continue
        declared = carried[column]
        metadata = {"doc": declared.doc, "unit": declared.unit}
        if column in stored:
            fields.append((column, declared.type.__name__, dataclasses.field(metadata=metadata)))
            continue
        default = declared.record_default()
        if default is None:
            raise ValueError(f"KPI {column}: the {record!r} record carries it since after "
                             "savmarl 0.1.0, so it needs a default (Kpi.default)")  # fmt: skip
        fields.append(
            (column, declared.type.__name__, dataclasses.field(default=default, metadata=metadata))
        )
    lines = [doc, "", "Fields:", ""]
    lines += [f"* ``{f[0]}``: {f[2].metadata['doc']}" for f in fields]
    cls = dataclasses.make_dataclass(
        name, fields, bases=(_Record,), namespace={**methods, "__doc__": "\n".join(lines)},
        frozen=True,
    )  # fmt: skip
    cls.RECORD = record
    cls.KPI_FIELDS = tuple(f[0] for f in fields if f[0] not in own)
    return made_in(cls, __name__)


def _week_from_summary(
    cls,
    week: int,
    reward: float,
    summary: EpisodeSummary,
    epsilon: float = float("nan"),
    loss: float = float("nan"),
    *,
    fares: bool = False,
) -> WeekRecord:
    """The record of a week from its summed reward and its KPIs (`FARE_KPIS` only with
    ``fares``: their defaults otherwise, as the files without them read)."""
    return cls(week=week, reward=reward, epsilon=epsilon, loss=loss, **_kpis(cls, summary, fares))


def _eval_from_summary(
    cls,
    after_week: int,
    eval_week: int,
    reward: float,
    summary: EpisodeSummary,
    *,
    fares: bool = False,
) -> EvalRecord:
    """The record of an evaluation week from its summed reward and its KPIs (`FARE_KPIS` only
    with ``fares``)."""
    kpis = _kpis(cls, summary, fares)
    return cls(after_week=after_week, eval_week=eval_week, reward=reward, **kpis)


def _kpis(cls, summary: EpisodeSummary, fares: bool) -> dict[str, Any]:
    return {
        name: getattr(summary, name) for name in cls.KPI_FIELDS if fares or name not in FARE_KPIS
    }


def week_record_class(kpis: Sequence[Kpi] = KPIS) -> type:
    """The week record made from the KPI declarations ``kpis`` (`WeekRecord` is made from
    `carried_kpis`; tests pass others to see records grow)."""
    return _record_class(
        "WeekRecord", "One training week (episode): its reward and KPIs.", "week", _WEEK_OWN,
        WEEK_COLUMNS, kpis, {"from_summary": classmethod(_week_from_summary)},
    )  # fmt: skip


def eval_record_class(kpis: Sequence[Kpi] = KPIS) -> type:
    """The evaluation record made from the KPI declarations ``kpis``."""
    return _record_class(
        "EvalRecord",
        "One evaluation week of a policy acting greedily (DQN) or by its mode (REINFORCE).",
        "eval", _EVAL_OWN, EVAL_COLUMNS, kpis,
        {"from_summary": classmethod(_eval_from_summary)},
    )  # fmt: skip


WeekRecord = week_record_class(carried_kpis())
"""One training week (episode): its reward and KPIs (fields: see its doc)."""
EvalRecord = eval_record_class(carried_kpis())
"""One evaluation week of a policy acting greedily (DQN) or by its mode (REINFORCE)."""


@dataclass(frozen=True)
class TrainResult:
    """The weeks trained so far, the evaluations and where the checkpoint is."""

    config: LearnerConfig
    weeks: list[WeekRecord]
    checkpoint: Path | None
    evaluations: list[EvalRecord] = dataclasses.field(default_factory=list)
    """Every evaluation week of every evaluation, in order."""
    validations: list[EvalRecord] = dataclasses.field(default_factory=list)
    """Every validation week of every evaluation, in order (none without ``validation_weeks``)."""
    selected_week: int | None = None
    """The training weeks done at the evaluation whose validation cost was lowest (None
    without validation weeks)."""

    def final_evaluation(self) -> list[EvalRecord]:
        """The evaluation after the last training week (empty if there is none)."""
        last = len(self.weeks)
        return [r for r in self.evaluations if r.after_week == last]

    @property
    def reported_week(self) -> int:
        """The training weeks done at the evaluation the run reports: the selected one, or
        the last."""
        return len(self.weeks) if self.selected_week is None else self.selected_week

    def reported_evaluation(self) -> list[EvalRecord]:
        """The evaluation the run reports: the one chosen on the validation weeks, or the
        final one without them."""
        return [r for r in self.evaluations if r.after_week == self.reported_week]


def mean_cost(records: list[EvalRecord]) -> float:
    """The mean weekly total cost of some evaluation weeks."""
    return float(np.mean([r.total_cost for r in records]))


def has_fares(scenario: Any) -> bool:
    """Whether ``scenario`` has fares (``fare_per_trip``), so that its revenue and profit are
    reported."""
    return getattr(scenario, "fare_per_trip", None) is not None


def written_fields(record_class: type, fares: bool) -> list[str]:
    """The fields of ``record_class`` a CSV holds: every one, `FARE_KPIS` only with
    ``fares``."""
    names = [f.name for f in dataclasses.fields(record_class)]
    return names if fares else [name for name in names if name not in FARE_KPIS]


def write_evaluations_csv(
    path: str | os.PathLike, records: list[EvalRecord], *, fares: bool = False
) -> Path:
    """One row per evaluation week, written atomically (`FARE_KPIS` only with ``fares``)."""
    fields = written_fields(EvalRecord, fares)
    rows = ([getattr(r, name) for name in fields] for r in records)
    return write_csv_atomic(path, fields, rows)


def write_weeks_csv(
    path: str | os.PathLike, records: list[WeekRecord], *, fares: bool = False
) -> Path:
    """One row per training week, written atomically (`FARE_KPIS` only with ``fares``)."""
    fields = written_fields(WeekRecord, fares)
    rows = ([getattr(r, name) for name in fields] for r in records)
    return write_csv_atomic(path, fields, rows)


def read_weeks_csv(path: str | os.PathLike) -> list[WeekRecord]:
    """The `WeekRecord`s of a ``weeks.csv``, with the exact values written; a column a KPI
    added since lacks takes its default (`savmarl.csv_records.read_records`)."""
    return read_records(path, WeekRecord)


def read_evaluations_csv(path: str | os.PathLike) -> list[EvalRecord]:
    """The `EvalRecord`s of an ``evaluation.csv`` or ``validation.csv``, as `read_weeks_csv`."""
    return read_records(path, EvalRecord)
