"""Regenerate the golden runs: ``python -m tests.sim.golden.make_golden``.

Do this only when a change to the dynamics is intended, and say so in the commit message. The
legacy run is the dynamics before the pick-up radius and split decisions; it is never
regenerated: ``max_pickup_min=inf`` with every parked vehicle following its zone's decision
must keep reproducing it.
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path

import numpy as np

from savmarl.scenario.builtins.atlanta21 import build_atlanta21
from savmarl.sim import Simulator

GOLDEN = Path(__file__).with_name("atlanta21_random_seed7_48h.json")
LEGACY = Path(__file__).with_name("atlanta21_random_seed7_48h_legacy.json")
HOURS = 48


def golden_run(legacy: bool = False) -> list[dict]:
    """48 hours of atlanta21 version 1 (the calibration both runs were recorded on), seed 7,
    destinations drawn uniformly from all zones.

    ``legacy``: no pick-up radius, and parked vehicles leave with their zone's decision.
    """
    scenario = build_atlanta21(version="1")
    if legacy:
        scenario = scenario.replace(max_pickup_min=math.inf)
    sim = Simulator(scenario)
    sim.reset(seed=7)
    decisions = np.random.default_rng(7)
    hours = []
    for _ in range(HOURS):
        destinations = decisions.integers(0, scenario.n_zones, scenario.n_zones)
        moves = sim.parked_moves(destinations) if legacy else None
        hours.append(sim.step(destinations, rebalance=moves).as_dict())
    return hours


if __name__ == "__main__":
    temporary = GOLDEN.with_suffix(".tmp")
    temporary.write_text(json.dumps(golden_run(), indent=1) + "\n")
    os.replace(temporary, GOLDEN)
    print(f"wrote {GOLDEN}")
