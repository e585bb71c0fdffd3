"""Recorded fixed-seed runs: a refactor that silently changes the dynamics fails here.

If a change to the dynamics is intended, regenerate with ``python -m tests.sim.golden.make_golden``
and say so. The legacy run (no pick-up radius, parked vehicles follow their zone's decision) is
the dynamics savmarl had before both existed, and must stay reachable.
"""

from __future__ import annotations

import json

import pytest

from tests.sim.golden.make_golden import GOLDEN, LEGACY, golden_run

ADDED_SINCE = {"empty_vehicle_hours", "revenue", "vehicle_time_cost", "profit"}
"""KPIs declared after the runs were recorded: present now, and none of them changes the rest."""


@pytest.mark.parametrize(
    ("path", "legacy"), [(GOLDEN, False), (LEGACY, True)], ids=["now", "legacy"]
)
def test_the_dynamics_match_the_recorded_run(path, legacy):
    recorded = json.loads(path.read_text())
    now = golden_run(legacy)
    assert len(now) == len(recorded)
    for hour, (got, want) in enumerate(zip(now, recorded, strict=True)):
        assert [key for key in got if key in want] == list(want), hour  # recorded order
        assert got.keys() - want.keys() == ADDED_SINCE, hour
        assert got["revenue"] == got["vehicle_time_cost"] == 0.0  # atlanta21 has no fares
        for key, value in want.items():
            # counts exactly; money and distances to float round-off of a reordered sum
            assert got[key] == pytest.approx(value, rel=1e-9, abs=1e-9), (hour, key)
