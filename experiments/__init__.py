"""The study's experiments and ours, one flat module each: `exp1`, `exp2`, `decentral`,
`fleet_size`, `rl4amod` (RL4AMOD's benchmark) and `benchmark` (every learner and
baseline on both). They share `runs` (what a run is and how it
executes), `backends` (local pool or Ray), `stats` (intervals, best of seeds, improvements)
and `report` (tables and figures read from saved results). See docs/experiments/README.md.

Each experiment module defines ``Args`` (its typed options, from which ``savmarl experiment
NAME`` is generated), ``QUICK`` (the ``--quick`` budgets), ``HELP`` and ``DESCRIPTION`` (its
command-line texts) and ``main(args)``, which runs it and returns the path of its report.
"""

from types import MappingProxyType

EXPERIMENTS = MappingProxyType(
    {
        "exp1": "savmarl.experiments.exp1",
        "exp2": "savmarl.experiments.exp2",
        "decentral": "savmarl.experiments.decentral",
        "fleet-size": "savmarl.experiments.fleet_size",
        "rl4amod": "savmarl.experiments.rl4amod",
        "benchmark": "savmarl.experiments.benchmark",
    }
)
"""Command name -> module of each experiment."""
