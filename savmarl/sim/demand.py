"""Trip requests: a Poisson process per origin, destination and hour."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from savmarl.scenario import ValueOfTime


class Requests(NamedTuple):
    """One hour's requests, sorted by time (minutes since the episode started)."""

    time: np.ndarray
    origin: np.ndarray
    destination: np.ndarray
    value_of_time: np.ndarray

    @staticmethod
    def build(
        time: np.ndarray, origin: np.ndarray, destination: np.ndarray, value_of_time: np.ndarray
    ) -> Requests:
        """Requests from plain arrays, sorted by time (stable, so equal times keep their order)."""
        time = np.asarray(time, dtype=np.float64)
        order = np.argsort(time, kind="stable")
        return Requests(
            time[order],
            np.asarray(origin, dtype=np.int64)[order],
            np.asarray(destination, dtype=np.int64)[order],
            np.asarray(value_of_time, dtype=np.float64)[order],
        )


def sample_hours(
    rng: np.random.Generator, rates: np.ndarray, t_start: float, value_of_time: ValueOfTime
) -> list[Requests]:
    """Draw consecutive hours of requests; ``rates[h]`` is the (n x n) expectation of hour h.

    The hours are drawn together (one call per array, not per hour) because per-call overhead
    dominates at this size. The draws depend only on the rates, never on the fleet's state, so
    a demand stream seeded alike yields the same clients whatever the policy does.
    """
    hours, n, _ = rates.shape
    counts = rng.poisson(rates).ravel()
    cell = np.repeat(np.arange(hours * n * n, dtype=np.int64), counts)
    hour, pair = np.divmod(cell, n * n)
    # within its hour a request's time is uniform, independent of its origin and destination
    time = t_start + 60.0 * (hour + rng.random(len(cell)))
    # keep float rounding from pushing a request onto the next hour's boundary
    np.minimum(time, np.nextafter(t_start + 60.0 * (hour + 1), -np.inf), out=time)
    order = np.argsort(time, kind="stable")
    time, pair = time[order], pair[order]
    vot = value_of_time.sample(rng, len(cell))
    bounds = np.searchsorted(time, t_start + 60.0 * np.arange(hours + 1), side="left")
    origin, destination = np.divmod(pair, n)
    return [
        Requests(time[a:b], origin[a:b], destination[a:b], vot[a:b])
        for a, b in zip(bounds[:-1], bounds[1:], strict=True)
    ]


def split_into_steps(hours: list[Requests], t_start: float, step_minutes: int) -> list[Requests]:
    """Consecutive hours of requests, from minute ``t_start``, cut into steps of
    ``step_minutes`` (which divides 60); at 60 the hours themselves."""
    if step_minutes == 60:
        return hours
    return list(StepBlocks.of(hours, t_start, step_minutes))


class StepBlocks:
    """Consecutive steps' requests held as one time-sorted block and cut on demand: a day of
    short steps is hundreds of them, most of which a short episode never asks for."""

    def __init__(self, columns: tuple[np.ndarray, ...], bounds: np.ndarray) -> None:
        self._columns = columns
        self._bounds = bounds

    @classmethod
    def of(cls, hours: list[Requests], t_start: float, step_minutes: int) -> StepBlocks:
        """The steps of ``step_minutes`` that cut ``hours`` of requests from ``t_start``."""
        columns = tuple(np.concatenate(c) for c in zip(*hours, strict=True)) if hours else ()
        if not columns:
            columns = tuple(np.zeros(0, dtype) for dtype in (float, np.int64, np.int64, float))
        steps = len(hours) * 60 // step_minutes
        edges = t_start + step_minutes * np.arange(steps + 1, dtype=np.float64)
        return cls(columns, np.searchsorted(columns[0], edges, side="left"))

    def __len__(self) -> int:
        return len(self._bounds) - 1

    def __getitem__(self, k: int) -> Requests:
        if not 0 <= k < len(self):
            raise IndexError(k)
        a, b = self._bounds[k], self._bounds[k + 1]
        return Requests(*(column[a:b] for column in self._columns))

    def __iter__(self):
        return (self[k] for k in range(len(self)))
