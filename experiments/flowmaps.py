"""Flow maps: where a policy sends its vehicles, and where its clients wait, by time of day.

A `FlowTally` adds up, over a run's steps, the relocation legs started between each pair of
zones (`savmarl.sim.Simulator.last_relocations`: decided rebalancing and routed drop-offs) and
the clients waiting in each zone at each step's end, both by time-of-day band. `tally_flows`
plays a policy to fill one; `plot_flow_maps` draws policies side by side, one row per band, on
one scale, so a thicker arrow in one panel is more legs than a thinner one in another.

Zones sit at their centroids. A scenario whose centroids lie on one line, such as RL4AMOD's
one-column grids, has no usable geometry: its zones are drawn on a circle instead.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from savmarl.envs.core import EnvConfig
from savmarl.errors import ConfigError
from savmarl.experiments.figures import figure_bytes, pyplot
from savmarl.io import write_bytes_atomic
from savmarl.scenario import HOURS_PER_DAY, Scenario

BANDS: tuple[tuple[str, int, int], ...] = (
    ("night 0-6h", 0, 6),
    ("morning 6-10h", 6, 10),
    ("midday 10-16h", 10, 16),
    ("evening 16-20h", 16, 20),
    ("late 20-24h", 20, 24),
)
"""The time-of-day bands, ``(label, first hour, end hour)``, that cover the day."""
_BAND_OF_HOUR = np.array([next(b for b, (_, lo, hi) in enumerate(BANDS) if lo <= h < hi)
                          for h in range(HOURS_PER_DAY)])  # fmt: skip
MOST_FLOWS = 40
"""Arrows drawn per panel at most: the largest flows (the caption says how many were left)."""


@dataclass
class FlowTally:
    """Relocations and waiting clients of a run's steps, by time-of-day band."""

    n_zones: int
    relocations: np.ndarray = field(init=False)
    """(bands, n, n) relocation legs started from zone i to zone j."""
    waiting: np.ndarray = field(init=False)
    """(bands, n) clients waiting for pick-up in each zone at the steps' ends, summed."""
    steps: np.ndarray = field(init=False)
    """(bands,) steps tallied in each band."""

    def __post_init__(self) -> None:
        n = self.n_zones
        self.relocations = np.zeros((len(BANDS), n, n), np.int64)
        self.waiting = np.zeros((len(BANDS), n), np.int64)
        self.steps = np.zeros(len(BANDS), np.int64)

    def observe(self, sim: Any, hour_of_week: int) -> None:
        """Add the step just simulated by ``sim``, which lay in ``hour_of_week``."""
        band = _BAND_OF_HOUR[hour_of_week % HOURS_PER_DAY]
        self.relocations[band] += sim.last_relocations
        self.waiting[band] += sim.waiting_per_zone()
        self.steps[band] += 1

    def mean_waiting(self) -> np.ndarray:
        """(bands, n) clients waiting in each zone at a step's end, on average over the band's
        steps (0 for a band without steps)."""
        return self.waiting / np.maximum(self.steps, 1)[:, None]


def tally_flows(
    scenario: Scenario,
    policy_name: str,
    config: EnvConfig,
    seeds: tuple[int, int],
    *,
    hours: int | None = None,
    checkpoint: str | os.PathLike | None = None,
) -> FlowTally:
    """Play ``policy_name`` (a baseline, or a learner with its ``checkpoint``) in the env of
    ``config`` with the env's and the policy's ``seeds`` for ``hours`` hours (None: the
    config's own episode) and tally its flows."""
    from savmarl.envs.parallel import FleetPlannerParallelEnv
    from savmarl.envs.rollout import play_episode, policy_env_config
    from savmarl.policies import PolicyContext, make_policy

    policy = make_policy(policy_name, PolicyContext.of_env(scenario, config, checkpoint))
    env = FleetPlannerParallelEnv(scenario, policy_env_config(policy, config, hours))
    tally = FlowTally(scenario.n_zones)

    def observe(core: Any) -> None:
        tally.observe(core.sim, core.last_metrics.hour_of_week)

    play_episode(env, policy, *seeds, on_step=observe)
    return tally


MAP_FILE = "flow_maps.png"
"""The report's flow maps, beside its other figures."""


def report_maps(
    evaluations: Any, arms: Sequence[Any], run_dir: str | os.PathLike, out: Path
) -> tuple[str, str] | None:
    """Draw the flow maps of a report: ``stay``, the best baseline, ``mpc`` and the best
    learner, each as its first seed's run played on the first evaluation week (the same
    clients for all). Returns the figure's ``(caption, file name)``, or None where none of
    them was evaluated."""
    from savmarl.experiments.headline import PERFECT_INFORMATION
    from savmarl.experiments.runs import CHECKPOINT, evaluation_policy_seed
    from savmarl.policies.seeds import evaluation_seed
    from savmarl.scenario import load_scenario

    first = {}
    for arm in arms:  # each label's run of its lowest seed, among those evaluated
        if arm.label in evaluations.arms and (
            arm.label not in first or arm.spec.seed < first[arm.label].spec.seed
        ):
            first[arm.label] = arm
    cost = {label: float(evaluations.reported(label).mean()) for label in first}
    baselines = [label for label, arm in first.items() if arm.spec.kind != "train"]
    fixed = [label for label in baselines if first[label].spec.method not in PERFECT_INFORMATION]
    learners = [label for label, arm in first.items() if arm.spec.kind == "train"]
    chosen = [label for label in baselines if first[label].spec.method == "stay"]
    chosen += sorted(fixed, key=cost.get)[:1]
    chosen += [label for label in baselines if first[label].spec.method == "mpc"]
    chosen += sorted(learners, key=cost.get)[:1]
    chosen = list(dict.fromkeys(chosen))
    if not chosen:
        return None
    panels = []
    for label in chosen:
        spec = first[label].spec
        scenario = load_scenario(spec.scenario)
        checkpoint = Path(run_dir) / spec.run_id / CHECKPOINT if spec.kind == "train" else None
        seeds = (evaluation_seed(0), evaluation_policy_seed(spec.seed, 0))
        tally = tally_flows(scenario, spec.method, spec.env, seeds, checkpoint=checkpoint)
        panels.append((f"{label}\nmean ${cost[label]:,.0f}/week over seeds", tally))
    plot_flow_maps(
        scenario, panels, out / MAP_FILE,
        title=f"{scenario.name}, evaluation week 0, each method's first seed",
    )  # fmt: skip
    caption = (
        "flow maps: where " + ", ".join(chosen) + " send their vehicles and where clients wait"
    )
    return caption, MAP_FILE


def zone_layout(scenario: Scenario) -> np.ndarray:
    """(n, 2) where each zone is drawn: its centroid, or a place on a circle where the
    centroids lie on one line (a scenario without geometry)."""
    xy = np.asarray(scenario.centroids_km, dtype=float)
    n = len(xy)
    centred = xy - xy.mean(axis=0)
    if n >= 3 and np.linalg.matrix_rank(centred, tol=1e-9 * max(1.0, np.abs(xy).max())) >= 2:
        return xy
    angle = np.pi / 2 - 2 * np.pi * np.arange(n) / max(n, 1)  # zone 0 on top, clockwise
    return np.stack([np.cos(angle), np.sin(angle)], axis=1)


def plot_flow_maps(
    scenario: Scenario,
    panels: Sequence[tuple[str, FlowTally]],
    path: str | os.PathLike,
    *,
    title: str = "",
) -> Path:
    """Draw each ``(label, tally)`` as a column, one row per time-of-day band: arrows between
    the zones for the relocations (width by count) and a disc per zone for the mean waiting
    clients (area by count). Every panel shares one scale; bands no run reached are left
    out. Writes a byte-identical PNG."""
    if not panels:
        raise ConfigError("panels", panels, "at least one (label, tally) to draw")
    n = scenario.n_zones
    for label, tally in panels:
        if tally.n_zones != n:
            raise ConfigError(f"panels[{label!r}]", tally.n_zones, f"a tally of {n} zones")
    plt = pyplot()
    xy = zone_layout(scenario)
    span = float(np.ptp(xy, axis=0).max()) or 1.0
    flows = np.stack([tally.relocations for _, tally in panels]).astype(float)
    waits = np.stack([tally.mean_waiting() for _, tally in panels])
    most_flow = flows.max() or 1.0
    most_wait = waits.max() or 1.0
    # the bands a run reached (a short episode lies in one or two): the others stay out
    bands = [b for b in range(len(BANDS)) if any(t.steps[b] for _, t in panels)]
    bands = bands or list(range(len(BANDS)))
    rows, columns = len(bands), len(panels)
    figure, axes = plt.subplots(
        rows, columns, figsize=(max(2.6 * columns + 0.4, 5.4), 2.5 * rows + 0.8), squeeze=False
    )
    for c, (label, tally) in enumerate(panels):
        for row, b in enumerate(bands):
            band = BANDS[b][0]
            ax = axes[row, c]
            ax.set_aspect("equal")
            ax.set_xticks([])
            ax.set_yticks([])
            sizes = 6 + 300 * waits[c, b] / most_wait
            ax.scatter(xy[:, 0], xy[:, 1], s=sizes, color="tab:red", alpha=0.45, zorder=3)
            ax.scatter(xy[:, 0], xy[:, 1], s=4, color="black", zorder=4)
            pairs = np.argwhere(flows[c, b] > 0)
            order = np.argsort(-flows[c, b][tuple(pairs.T)], kind="stable")
            drawn = pairs[order[:MOST_FLOWS]]
            for i, j in drawn:
                share = flows[c, b, i, j] / most_flow
                ax.annotate(
                    "", xy=xy[j], xytext=xy[i],
                    arrowprops={"arrowstyle": "-|>", "lw": 0.3 + 4.0 * share,
                                "color": "tab:blue", "alpha": 0.35 + 0.6 * share,
                                "shrinkA": 2, "shrinkB": 2, "mutation_scale": 6},
                )  # fmt: skip
            left = len(pairs) - len(drawn)
            moved = int(tally.relocations[b].sum())
            note = f"{moved:,} legs" + (f", {left} small flows not drawn" if left else "")
            ax.set_xlabel(note, fontsize=7)
            ax.set_xlim(xy[:, 0].min() - 0.08 * span, xy[:, 0].max() + 0.08 * span)
            ax.set_ylim(xy[:, 1].min() - 0.08 * span, xy[:, 1].max() + 0.08 * span)
            if row == 0:
                ax.set_title(label, fontsize=9)
            if c == 0:
                ax.set_ylabel(band, fontsize=8)
    figure.suptitle(
        (title + "\n" if title else "")
        + f"arrows: relocation legs (widest {most_flow:,.0f}); discs: mean clients waiting "
        f"(largest {most_wait:,.1f})",
        fontsize=9,
    )
    figure.tight_layout()
    return write_bytes_atomic(path, figure_bytes(figure))
