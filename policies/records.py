"""The records of a training run: its weeks, its evaluations, and the CSVs they are written to."""

from __future__ import annotations

import dataclasses
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from savmarl.io import write_csv_atomic
from savmarl.policies.config import LearnerConfig
from savmarl.sim import EpisodeSummary


@dataclass(frozen=True)
class WeekRecord:
    """One training week (episode): its reward and KPIs."""

    week: int
    reward: float
    """Sum of the env's hourly rewards over the week."""
    paper_reward: float
    total_cost: float
    wait_cost: float
    empty_cost: float
    parking_cost: float
    requests: int
    served: int
    abandoned: int
    mean_wait_min: float
    empty_km_share: float
    utilisation: float
    epsilon: float
    """DQN's exploration rate at the week's end (nan for REINFORCE)."""
    loss: float
    """The last update's loss (nan before the first update)."""

    @classmethod
    def from_summary(
        cls,
        week: int,
        reward: float,
        summary: EpisodeSummary,
        epsilon: float = float("nan"),
        loss: float = float("nan"),
    ) -> WeekRecord:
        """The record of a week from its summed reward and its KPIs."""
        return cls(
            week=week, reward=reward, paper_reward=summary.paper_reward,
            total_cost=summary.total_cost, wait_cost=summary.wait_cost,
            empty_cost=summary.empty_cost, parking_cost=summary.parking_cost,
            requests=summary.requests, served=summary.served, abandoned=summary.abandoned,
            mean_wait_min=summary.mean_wait_min, empty_km_share=summary.empty_km_share,
            utilisation=summary.utilisation, epsilon=epsilon, loss=loss,
        )  # fmt: skip


@dataclass(frozen=True)
class EvalRecord:
    """One evaluation week of a policy acting greedily (DQN) or by its mode (REINFORCE)."""

    after_week: int
    """Training weeks done when it was evaluated (a baseline's: its run's weeks)."""
    eval_week: int
    """Index of the evaluation week, 0..eval_weeks-1; its env seed is `evaluation_seed`."""
    total_cost: float
    """The week's dollars: waiting, empty driving and parking."""
    paper_reward: float
    """The week's sum of the study's hourly rewards."""
    reward: float
    """The week's sum of the env's hourly rewards (what the learner learns from)."""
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

    @classmethod
    def from_summary(
        cls, after_week: int, eval_week: int, reward: float, summary: EpisodeSummary
    ) -> EvalRecord:
        """The record of an evaluation week from its summed reward and its KPIs."""
        own = ("after_week", "eval_week", "reward")
        names = [f.name for f in dataclasses.fields(cls) if f.name not in own]
        return cls(
            after_week=after_week, eval_week=eval_week, reward=reward,
            **{name: getattr(summary, name) for name in names},
        )  # fmt: skip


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


def write_evaluations_csv(path: str | os.PathLike, records: list[EvalRecord]) -> Path:
    """One row per evaluation week, written atomically."""
    fields = [f.name for f in dataclasses.fields(EvalRecord)]
    rows = ([getattr(r, name) for name in fields] for r in records)
    return write_csv_atomic(path, fields, rows)


def write_weeks_csv(path: str | os.PathLike, records: list[WeekRecord]) -> Path:
    """One row per training week, written atomically."""
    fields = [f.name for f in dataclasses.fields(WeekRecord)]
    rows = ([getattr(r, name) for name in fields] for r in records)
    return write_csv_atomic(path, fields, rows)
