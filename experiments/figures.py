"""The report's figures, drawn from ``results.csv`` alone as byte-identical PNG files.

matplotlib is imported inside the functions that draw: importing the experiments for the
command line's parser stays light.
"""

from __future__ import annotations

import io
import math
import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from savmarl.errors import SavmarlError
from savmarl.experiments.results import Results
from savmarl.experiments.stats import Estimate, estimate
from savmarl.experiments.tables import best_of_first
from savmarl.io import write_bytes_atomic

COMPONENTS = [
    ("wait_cost", "waiting"),
    ("empty_cost", "empty driving"),
    ("parking_cost", "parking"),
]
"""The parts of the weekly cost, as the stacked bars show them."""


def figure_bytes(figure) -> bytes:
    """A matplotlib figure as PNG bytes, without metadata (the same figure, the same bytes),
    and closed."""
    buffer = io.BytesIO()
    # no metadata: the same results draw byte-identical files
    figure.savefig(buffer, format="png", dpi=110, metadata={"Software": None})
    import matplotlib.pyplot as plt

    plt.close(figure)
    return buffer.getvalue()


def pyplot():
    """matplotlib's pyplot on the Agg backend, imported only when a figure is drawn."""
    try:
        import matplotlib
    except ImportError:
        raise SavmarlError("the figures need matplotlib, a dependency of savmarl") from None

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_learning_curves(
    results: Results,
    panels: dict[str, Sequence[str]],
    path: str | os.PathLike,
    *,
    best_seeds: int = 2,
    title: str = "",
) -> Path:
    """One panel per group of arms: the mean weekly reward over seeds with its 95% band, and
    the study's best-of-``best_seeds`` curve dashed."""
    plt = pyplot()
    columns = min(len(panels), 3)
    rows = math.ceil(len(panels) / columns)
    width = 5.2 if columns == 3 else 6.4
    figure, axes = plt.subplots(
        rows, columns, figsize=(width * columns, 4.0 * rows), squeeze=False, sharey=True
    )
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for ax, (name, arms) in zip(axes.flat, panels.items(), strict=False):
        for i, arm in enumerate(arms):
            colour = colours[i % len(colours)]
            curves = results.curves(arm)
            weeks = np.arange(1, curves.shape[1] + 1)
            stats = [estimate(curves[:, w]) for w in range(curves.shape[1])]
            mean = np.array([s.mean for s in stats])
            half = np.array([s.ci95 for s in stats])
            ax.plot(weeks, mean, color=colour, label=f"{arm} (mean of {curves.shape[0]})")
            if curves.shape[0] > 1:
                ax.fill_between(weeks, mean - half, mean + half, color=colour, alpha=0.15)
            if curves.shape[0] >= best_seeds:
                best = best_of_first(curves, best_seeds)
                ax.plot(
                    weeks,
                    best,
                    color=colour,
                    linestyle="--",
                    linewidth=0.9,
                    label=f"{arm} (best of {best_seeds})",
                )
        ax.set_title(name)
        ax.set_xlabel("training week")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    for ax in axes[:, 0]:
        ax.set_ylabel("training-week reward (higher is better)")
    for ax in list(axes.flat)[len(panels) :]:
        ax.set_visible(False)
    if title:
        figure.suptitle(title)
    figure.tight_layout()
    return write_bytes_atomic(path, figure_bytes(figure))


def plot_component_costs(
    results: Results,
    arms: Sequence[str],
    path: str | os.PathLike,
    *,
    tail: int,
    labels: Sequence[str] | None = None,
    title: str = "",
) -> Path:
    """Stacked bars of the weekly waiting, empty-driving and parking costs of each arm,
    averaged over its last ``tail`` weeks and its seeds; the whisker is the total's 95%
    interval over seeds."""
    plt = pyplot()
    figure, ax = plt.subplots(figsize=(max(5.0, 1.1 * len(arms) + 2), 4.2))
    x = np.arange(len(arms))
    bottom = np.zeros(len(arms))
    for column, label in COMPONENTS:
        height = np.array([results.tail(arm, column, tail).mean() for arm in arms])
        ax.bar(x, height, bottom=bottom, label=label, width=0.65)
        bottom += height
    totals = [estimate(results.tail(arm, "total_cost", tail)) for arm in arms]
    errors = np.array([0.0 if math.isnan(t.ci95) else t.ci95 for t in totals])
    ax.errorbar(x, bottom, yerr=errors, fmt="none", ecolor="black", capsize=3, linewidth=0.8)
    ax.set_xticks(x, labels or arms, rotation=30, ha="right", fontsize=8)
    ax.set_ylabel(f"cost per week ($), mean of the last {tail} weeks")
    ax.grid(axis="y", alpha=0.3)
    ax.legend(fontsize=8)
    if title:
        ax.set_title(title)
    figure.tight_layout()
    return write_bytes_atomic(path, figure_bytes(figure))


def plot_fleet_kpis(
    fleets: Sequence[int],
    kpis: dict[str, Sequence[Estimate]],
    path: str | os.PathLike,
    *,
    targets: dict[str, float] | None = None,
    title: str = "",
) -> Path:
    """One panel per KPI against the fleet size, with 95% intervals over seeds and the
    service targets as horizontal lines."""
    plt = pyplot()
    columns = 2
    rows = math.ceil(len(kpis) / columns)
    figure, axes = plt.subplots(rows, columns, figsize=(9.5, 3.3 * rows), squeeze=False)
    for ax, (name, values) in zip(axes.flat, kpis.items(), strict=False):
        mean = np.array([v.mean for v in values])
        half = np.array([0.0 if math.isnan(v.ci95) else v.ci95 for v in values])
        ax.errorbar(fleets, mean, yerr=half, marker="o", capsize=3)
        if mean.min() > 0 and mean.max() / mean.min() > 20:
            ax.set_yscale("log")  # waits explode in a fleet that is too small
        if targets and name in targets:
            ax.axhline(targets[name], color="grey", linestyle="--", linewidth=0.9, label="target")
            ax.legend(fontsize=8)
        ax.set_xlabel("fleet size (SAVs)")
        ax.set_ylabel(name)
        ax.grid(alpha=0.3)
    for ax in list(axes.flat)[len(kpis) :]:
        ax.set_visible(False)
    if title:
        figure.suptitle(title)
    figure.tight_layout()
    return write_bytes_atomic(path, figure_bytes(figure))


def plot_evaluation_curves(
    panels: dict[str, dict[str, Sequence[tuple[int, float]]]],
    path: str | os.PathLike,
    *,
    ylabel: str = "greedy evaluation cost ($k/week, lower is better)",
    title: str = "",
) -> Path:
    """One panel per configuration: each run's training-time greedy evaluations, as (after
    training week, cost in dollars) points, one line per run (named by its label)."""
    plt = pyplot()
    columns = min(len(panels), 2)
    rows = math.ceil(len(panels) / columns)
    figure, axes = plt.subplots(
        rows, columns, figsize=(6.4 * columns, 4.0 * rows), squeeze=False, sharey=True
    )
    for ax, (name, runs) in zip(axes.flat, panels.items(), strict=False):
        for run, points in runs.items():
            weeks = [week for week, _ in points]
            ax.plot(weeks, [cost / 1000 for _, cost in points], marker="o", markersize=3,
                    label=run)  # fmt: skip
        ax.set_title(name, fontsize=9)
        ax.set_xlabel("training week")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    for ax in axes[:, 0]:
        ax.set_ylabel(ylabel)
    for ax in list(axes.flat)[len(panels) :]:
        ax.set_visible(False)
    if title:
        figure.suptitle(title, fontsize=10)
    figure.tight_layout()
    return write_bytes_atomic(path, figure_bytes(figure))
