"""The statistics of the reports: means with Student-t intervals, best of seeds, improvements.

Rewards are higher-is-better (they are minus costs), so "best" is the maximum and a positive
improvement means better.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Estimate:
    """A sample's mean, sample standard deviation and 95% confidence interval for the mean."""

    mean: float
    std: float
    """Sample standard deviation (n - 1 in the denominator); nan for one value."""
    ci95: float
    """Half-width of the 95% interval, t(0.975, n - 1) * std / sqrt(n); nan for one value."""
    n: int

    @property
    def low(self) -> float:
        """The interval's lower end."""
        return self.mean - self.ci95

    @property
    def high(self) -> float:
        """The interval's upper end."""
        return self.mean + self.ci95

    def as_dict(self) -> dict[str, float | int | None]:
        """JSON-ready, with nan written as None."""
        return {
            "mean": _json(self.mean),
            "std": _json(self.std),
            "ci95": _json(self.ci95),
            "low": _json(self.low),
            "high": _json(self.high),
            "n": self.n,
        }


def t_quantile(df: int, level: float = 0.95) -> float:
    """The two-sided Student-t critical value: t(1 - (1 - level) / 2, df)."""
    if df < 1:
        raise ValueError(f"df: got {df}, expected an integer >= 1")
    # imported here: the command line's parser imports the experiments, and scipy.stats is slow
    from scipy import stats as scipy_stats

    return float(scipy_stats.t.ppf(1 - (1 - level) / 2, df))


def estimate(values: Sequence[float]) -> Estimate:
    """Mean, sample std and 95% Student-t interval of ``values`` (seeds, say)."""
    array = np.asarray(values, dtype=float)
    n = int(array.size)
    if n == 0:
        return Estimate(math.nan, math.nan, math.nan, 0)
    mean = float(array.mean())
    if n == 1:
        return Estimate(mean, math.nan, math.nan, 1)
    std = float(array.std(ddof=1))
    return Estimate(mean, std, t_quantile(n - 1) * std / math.sqrt(n), n)


def best_of(curves: Sequence[Sequence[float]]) -> np.ndarray:
    """Week by week, the best (highest) reward over the seeds' curves: the study's protocol."""
    array = np.asarray(curves, dtype=float)
    if array.ndim != 2 or array.shape[0] == 0:
        raise ValueError("best_of: expected one curve per seed, all of the same length")
    return array.max(axis=0)


def improvement(a: float, b: float) -> float:
    """Percentage improvement of reward ``a`` over reference ``b``: (a - b) / |b| * 100.

    Rewards are negative costs, so ``a = -1,270`` against ``b = -1,290`` is +1.55%: a higher
    (less negative) reward is a positive improvement.
    """
    if b == 0:
        return math.nan
    return (a - b) / abs(b) * 100.0


def _json(value: float) -> float | None:
    return None if math.isnan(value) else value
