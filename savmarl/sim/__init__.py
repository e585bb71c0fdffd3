"""The simulator core. It imports no gymnasium, pettingzoo or torch."""

from savmarl.sim.demand import Requests, sample_hours
from savmarl.sim.invariants import InvariantError, check_invariants
from savmarl.sim.metrics import (
    KPIS,
    EpisodeSummary,
    HourMetrics,
    Kpi,
    hour_reward,
    kpi_names,
    summarize,
)
from savmarl.sim.simulator import Simulator
from savmarl.sim.state import STATE_NAMES, SimState

__all__ = [
    "KPIS",
    "STATE_NAMES",
    "EpisodeSummary",
    "HourMetrics",
    "InvariantError",
    "Kpi",
    "Requests",
    "SimState",
    "Simulator",
    "check_invariants",
    "hour_reward",
    "kpi_names",
    "sample_hours",
    "summarize",
]
