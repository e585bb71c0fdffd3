"""`Tally`: the running sums of an import, from which the scenario is computed."""

from __future__ import annotations

import datetime as dt
from dataclasses import dataclass, field

import numpy as np

from savmarl.scenario.model import HOURS_PER_DAY, HOURS_PER_WEEK
from savmarl.scenario.trips.schema import REASONS
from savmarl.scenario.trips.values import EPOCH_DATE


@dataclass
class Tally:
    """The running sums of an import: what the scenario is computed from."""

    n: int
    counts: np.ndarray = field(init=False)
    """Used trips by (hour of week, origin, destination)."""
    duration_sum: np.ndarray = field(init=False)
    duration_n: np.ndarray = field(init=False)
    distance_sum: np.ndarray = field(init=False)
    distance_n: np.ndarray = field(init=False)
    days: set[int] = field(default_factory=set)
    """Days (since 1970-01-01) on which a used trip departs."""
    records: int = 0
    used: int = 0
    zero_distance: int = 0
    bad: dict[str, int] = field(default_factory=lambda: dict.fromkeys(REASONS, 0))
    examples: dict[str, list[str]] = field(default_factory=lambda: {r: [] for r in REASONS})

    def __post_init__(self) -> None:
        n = self.n
        self.counts = np.zeros((HOURS_PER_WEEK, n, n))
        self.duration_sum = np.zeros((HOURS_PER_DAY, n, n))
        self.duration_n = np.zeros((HOURS_PER_DAY, n, n))
        self.distance_sum = np.zeros((n, n))
        self.distance_n = np.zeros((n, n))

    def days_per_weekday(self) -> np.ndarray:
        """Days of each weekday (Mon first) present."""
        days = np.fromiter(self.days, dtype=np.int64, count=len(self.days))
        return np.bincount((days + 3) % 7, minlength=7)  # 1970-01-01 was a Thursday

    def day_range(self) -> tuple[str | None, str | None]:
        """The first and last day present, ISO dates."""
        if not self.days:
            return None, None
        first, last = (EPOCH_DATE + dt.timedelta(days=d) for d in (min(self.days), max(self.days)))
        return first.isoformat(), last.isoformat()
