"""TensorBoard event files of a training run, written from its records.

`TrainingLog` is fed what training has already computed: the week and evaluation records, the
learner's counters and last loss, gradient norm and entropy. It draws nothing and steps
nothing, so a run's results are the same with or without it. Its files go in ``FOLDER/``
(``OUT/tb/`` for ``savmarl train``), and a small ``logged.json`` beside them counts the weeks
already written, so a resumed run appends the weeks after those and repeats none.

The tags (docs/watching.md):

* ``train/<field>``: each training week's cost, study reward, reward, cost components and
  service KPIs (every numeric field of `WeekRecord` but ``week``, ``epsilon`` and ``loss``);
* ``learner/epsilon`` (DQN's exploration), ``learner/entropy`` (PPO), ``learner/loss``,
  ``learner/grad_norm`` (before clipping), ``learner/updates``, where defined;
* ``speed/steps_per_s``: env steps a second over the week, evaluation included;
* ``eval/<kpi>`` and ``validation/<kpi>``: the mean over the greedy evaluation (validation)
  weeks, at the training weeks done, for ``total_cost``, ``paper_reward``,
  ``mean_wait_min`` and ``relocations``; ``eval/week_<i>/total_cost``: each week's cost;
* the resolved config as hparams (``learner.<field>``, ``env.<option>``) with
  ``eval/total_cost`` as their metric.

The writer is tensorboardX's (a small, maintained library: protobuf and numpy), imported when
a log is opened, so nothing of it loads for ``--help`` or a run without logging.
"""

from __future__ import annotations

import dataclasses
import math
import os
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from savmarl.errors import SavmarlError
from savmarl.io import read_json, write_json_atomic

LOGGED = "logged.json"
"""The file, among the event files, that counts the weeks already written."""
EVAL_TAGS = ("total_cost", "paper_reward", "mean_wait_min", "relocations")
"""The evaluation records' fields logged as means under ``eval/`` and ``validation/``."""
_WEEK_SKIPPED = ("week", "epsilon", "loss")
HPARAM_METRIC = "eval/total_cost"


def flat_hparams(values: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    """``values`` flattened to ``prefix.name`` keys whose values TensorBoard's hparams take
    (bool, int, float, str); anything else (None, a tuple) as its text."""
    flat: dict[str, Any] = {}
    for name, value in values.items():
        key = f"{prefix}{name}"
        if isinstance(value, Mapping):
            flat.update(flat_hparams(value, f"{key}."))
        elif isinstance(value, bool | int | float | str):
            flat[key] = value
        else:
            flat[key] = str(value)
    return flat


def learner_stats(learner: Any) -> dict[str, float]:
    """What a learner exposes about its last update, nan where it has none."""
    stats = {"loss": float(getattr(learner, "last_loss", math.nan))}
    stats["epsilon"] = float(learner.exploration())
    for name, attribute in (("grad_norm", "last_grad_norm"), ("entropy", "last_entropy")):
        stats[name] = float(getattr(learner, attribute, math.nan))
    stats["updates"] = float(getattr(learner, "updates", math.nan))
    stats["steps"] = float(getattr(learner, "steps", math.nan))
    return stats


class TrainingLog:
    """A training run's TensorBoard events in ``folder`` (created if needed)."""

    def __init__(
        self,
        folder: str | os.PathLike,
        hparams: Mapping[str, Any] | None = None,
        metric: str = HPARAM_METRIC,
    ) -> None:
        self.folder = Path(folder)
        self.logged = _logged_weeks(self.folder / LOGGED)
        """Weeks already in the event files (written by an earlier, interrupted process)."""
        self._hparams = flat_hparams(hparams or {})
        self.metric = metric
        """The scalar tag the hparams view shows beside the hparams."""
        self._writer: Any = None
        self._clock = time.perf_counter()
        self._steps: float | None = None

    @property
    def writer(self) -> Any:
        """The event writer, opened at the first event: a rerun of a finished run, which
        logs nothing, leaves no empty event file."""
        if self._writer is None:
            from tensorboardX import SummaryWriter  # only when a run logs

            self.folder.mkdir(parents=True, exist_ok=True)
            # a file of its own per process: one named by the second alone could be
            # overwritten by a resume started within the same second
            suffix = f".from{self.logged:05d}.{os.getpid()}"
            self._writer = SummaryWriter(logdir=str(self.folder), filename_suffix=suffix)
            if self._hparams and self.logged == 0:  # one hparams session a run, not a resume
                from tensorboardX.summary import hparams as hparams_summary

                experiment, start, _ = hparams_summary(self._hparams, {self.metric: math.nan})
                self._writer.file_writer.add_summary(experiment)
                self._writer.file_writer.add_summary(start)
        return self._writer

    def catch_up(
        self,
        weeks: Sequence[Any],
        evaluations: Sequence[Any],
        validations: Sequence[Any],
        steps: int = 0,
    ) -> None:
        """Log the weeks (and their evaluations) a resumed run's checkpoint holds that the
        event files lack (a process stopped after its checkpoint but before its log); the
        learner has taken ``steps`` env steps so far."""
        self._clock, self._steps = time.perf_counter(), steps
        for record in weeks[self.logged :]:
            self._week(record, {})
            after = record.week + 1
            self._evaluations("eval", [r for r in evaluations if r.after_week == after])
            self._evaluations("validation", [r for r in validations if r.after_week == after])
        self._mark(len(weeks))

    def week(
        self,
        record: Any,
        stats: Mapping[str, float],
        evaluations: Sequence[Any] = (),
        validations: Sequence[Any] = (),
    ) -> None:
        """Log one training week, its learner's ``stats`` (`learner_stats`) and the
        evaluation and validation weeks played after it."""
        if record.week < self.logged:  # already in the event files
            return
        now = time.perf_counter()
        steps = stats.get("steps")
        if steps is not None and self._steps is not None and now > self._clock:
            self.writer.add_scalar(
                "speed/steps_per_s", (steps - self._steps) / (now - self._clock), record.week + 1
            )
        self._clock, self._steps = now, steps
        self._week(record, stats)
        self._evaluations("eval", evaluations)
        self._evaluations("validation", validations)
        self._mark(record.week + 1)

    def scalar(self, tag: str, value: float, step: int) -> None:
        """One more scalar (a tuning trial's cost), written with the next week's flush."""
        self.writer.add_scalar(tag, value, step)

    def _week(self, record: Any, stats: Mapping[str, float]) -> None:
        step = record.week + 1  # the training weeks done, as the evaluations' after_week
        for field in dataclasses.fields(record):
            value = getattr(record, field.name)
            if field.name not in _WEEK_SKIPPED and _finite(value):
                self.writer.add_scalar(f"train/{field.name}", value, step)
        learner = {"epsilon": record.epsilon, "loss": record.loss, **stats}
        for name in ("epsilon", "entropy", "loss", "grad_norm", "updates"):
            if _finite(learner.get(name)):
                self.writer.add_scalar(f"learner/{name}", learner[name], step)

    def _evaluations(self, kind: str, records: Sequence[Any]) -> None:
        if not records:
            return
        step = records[0].after_week
        for name in EVAL_TAGS:
            values = [getattr(r, name) for r in records]
            self.writer.add_scalar(f"{kind}/{name}", sum(values) / len(values), step)
        self.writer.add_scalar(f"{kind}/weeks", len(records), step)
        if kind == "eval":
            for r in records:
                self.writer.add_scalar(f"eval/week_{r.eval_week}/total_cost", r.total_cost, step)

    def _mark(self, weeks: int) -> None:
        if weeks <= self.logged:
            return
        # events first, then the count: a crash between the two repeats a week, never loses one
        self.writer.flush()
        if weeks > self.logged:
            self.logged = weeks
            write_json_atomic(self.folder / LOGGED, {"weeks": weeks})

    def close(self, final_cost: float | None = None) -> None:
        """Close the event file; with ``final_cost`` (the reported cost, which the hparams
        view shows as the metric's last value) end the hparams session."""
        if self._writer is None:  # nothing was logged
            return
        if self._hparams and final_cost is not None and _finite(final_cost):
            from tensorboardX.summary import hparams as hparams_summary

            _, _, end = hparams_summary(self._hparams, {self.metric: final_cost})
            self.writer.file_writer.add_summary(end)
        self._writer.close()
        self._writer = None


def _logged_weeks(marker: Path) -> int:
    """The weeks ``marker`` counts; 0 if it is missing or unreadable (an edited file): the
    log then repeats weeks rather than stop a training run."""
    try:
        weeks = read_json(marker, "TensorBoard week count")["weeks"]
    except (OSError, SavmarlError, KeyError, TypeError):
        return 0
    return weeks if isinstance(weeks, int) and weeks >= 0 else 0


def _finite(value: Any) -> bool:
    return isinstance(value, int | float) and math.isfinite(value)
