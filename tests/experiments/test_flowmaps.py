"""Flow maps: the tally of relocations and waits by band, the layout, and the drawing."""

from __future__ import annotations

import numpy as np
import pytest

from savmarl.envs.core import EnvConfig
from savmarl.errors import ConfigError
from savmarl.experiments.flowmaps import BANDS, FlowTally, plot_flow_maps, zone_layout
from savmarl.scenario import get_builtin
from savmarl.sim import Simulator
from tests.cities import line_city, requests


def test_the_tally_adds_each_step_relocations_and_waits_to_its_band():
    sim = Simulator(line_city(spaces=(1, 1, 1), initial=(1, 0, 1), fees=(2.0, 1.0, 0.5)))
    sim.reset(seed=0)
    tally = FlowTally(3)
    moves = np.zeros((3, 3), np.int64)
    moves[0, 1] = 1  # 00:00: zone 0's vehicle leaves for zone 1
    sim.step(np.array([0, 1, 2]), requests(), rebalance=moves)
    tally.observe(sim, hour_of_week=0)
    # tallied as 07:00 of the next day (hour of week 31): a client in zone 0 at t=119 is
    # assigned the vehicle now in zone 1, 10 min away, so they still wait at the step's end
    sim.step(np.array([0, 1, 2]), requests((119.0, 0, 2)))
    tally.observe(sim, hour_of_week=31)
    night, morning = 0, 1
    assert BANDS[night][1:] == (0, 6) and BANDS[morning][1:] == (6, 10)
    assert tally.relocations[night].tolist() == [[0, 1, 0], [0, 0, 0], [0, 0, 0]]
    assert tally.relocations[morning].sum() == 0
    assert tally.waiting[morning].tolist() == [1, 0, 0]  # still waiting at the step's end
    assert tally.steps.tolist() == [1, 1, 0, 0, 0]
    assert tally.mean_waiting()[morning].tolist() == [1.0, 0.0, 0.0]
    assert tally.mean_waiting()[2].tolist() == [0.0, 0.0, 0.0]  # a band without steps


def test_zones_on_one_line_are_laid_out_on_a_circle():
    city = line_city(spaces=(1, 1, 1, 1), initial=(1, 0, 0, 0), fees=(1.0,) * 4)
    layout = zone_layout(city)
    assert np.allclose(np.hypot(layout[:, 0], layout[:, 1]), 1.0)
    assert len({tuple(np.round(p, 6)) for p in layout}) == 4
    atlanta = get_builtin("atlanta21")
    assert np.array_equal(zone_layout(atlanta), atlanta.centroids_km)


def test_the_maps_are_drawn_side_by_side_and_byte_identical(tmp_path):
    scenario = get_builtin("atlanta21")
    rng = np.random.default_rng(0)
    panels = []
    for label in ("stay", "mpc"):
        tally = FlowTally(scenario.n_zones)
        tally.relocations[:] = rng.integers(0, 5, tally.relocations.shape)
        tally.waiting[:] = rng.integers(0, 9, tally.waiting.shape)
        tally.steps[:] = 4
        panels.append((label, tally))
    first = plot_flow_maps(scenario, panels, tmp_path / "a.png", title="atlanta21")
    second = plot_flow_maps(scenario, panels, tmp_path / "b.png", title="atlanta21")
    assert first.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert first.read_bytes() == second.read_bytes()
    panels[1][1].relocations[0, 0, 1] += 50  # another flow draws another map
    third = plot_flow_maps(scenario, panels, tmp_path / "c.png", title="atlanta21")
    assert third.read_bytes() != first.read_bytes()


def test_a_tally_of_another_city_is_refused(tmp_path):
    with pytest.raises(ConfigError, match="tally of 21 zones"):
        plot_flow_maps(get_builtin("atlanta21"), [("stay", FlowTally(3))], tmp_path / "x.png")
    with pytest.raises(ConfigError, match="panels"):
        plot_flow_maps(get_builtin("atlanta21"), [], tmp_path / "x.png")


def test_a_played_policy_tallies_the_relocations_its_run_reports():
    from savmarl.envs.planner import action_table
    from savmarl.envs.rollout import run_policy, run_seeds
    from savmarl.experiments.flowmaps import tally_flows
    from savmarl.policies import PolicyContext, make_policy

    scenario = get_builtin("atlanta21")
    stay = tally_flows(scenario, "stay", EnvConfig(), run_seeds(3), hours=24)
    assert stay.relocations.sum() == 0 and stay.steps.sum() == 24
    moved = tally_flows(scenario, "imbalance", EnvConfig(), run_seeds(3), hours=24)
    table = action_table(scenario, "nearest", 4)
    policy = make_policy("imbalance", PolicyContext(scenario, table))
    run = run_policy(scenario, policy, weeks=None, seed=3, config=EnvConfig(episode_hours=24))
    assert moved.relocations.sum() == run.summary.relocations > 0
    assert moved.waiting.sum() == sum(h.waiting for h in run.hours)
