"""``savmarl render``: a GIF of a policy's hours, one frame an hour; bad arguments: one line."""

from __future__ import annotations

import numpy as np
import pytest
from PIL import Image

from savmarl.cli import main
from savmarl.envs.decisions import HourPlan
from savmarl.envs.render import moves_of


def test_render_writes_one_frame_an_hour(tmp_path, capsys):
    out = tmp_path / "film.gif"
    assert main(["render", "--policy", "imbalance", "--hours", "3", "--size", "200",
                 "--out", str(out)]) == 0  # fmt: skip
    assert "rendered 3 hours of atlanta21 under imbalance" in capsys.readouterr().err
    with Image.open(out) as film:
        assert film.n_frames == 3 and film.size == (200, 200)


def test_render_draws_the_flow_map_of_the_hours_it_plays(tmp_path, capsys):
    # flow_mpc reads the simulator: the render hands it over as every run does
    film, drawn = tmp_path / "film.gif", tmp_path / "map.png"
    argv = ["render", "--policy", "flow_mpc", "--hours", "2", "--size", "200", "--map",
            str(drawn)]  # fmt: skip
    assert main([*argv, "--out", str(film)]) == 0
    assert drawn.read_bytes().startswith(b"\x89PNG") and film.exists()
    assert f"{film}, {drawn}" in capsys.readouterr().err
    alone = tmp_path / "alone.png"
    assert main([*argv[:-1], str(alone)]) == 0  # the map alone, no film
    assert alone.read_bytes() == drawn.read_bytes()  # the same hours draw the same map


@pytest.mark.parametrize(
    ("options", "expected"),
    [
        (["--map", "map.jpg"], "--map"),
        (["--hours", "0"], "--hours"),
        (["--hours", "100000"], "--hours"),
        (["--out", "film.mp4"], "--out"),
        (["--policy", "nope"], "--policy"),
        (["--scenario", "nowhere"], "scenario"),
    ],
)
def test_bad_arguments_are_one_line_and_status_2(tmp_path, capsys, options, expected):
    argv = ["render", "--out", str(tmp_path / "f.gif"), *options]
    try:
        status = main(argv)
    except SystemExit as stop:  # argparse's own checks
        status = stop.code
    assert status == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert expected in lines[-1]
    assert len([line for line in lines if "error" in line]) == 1
    assert not (tmp_path / "f.gif").exists()


def test_moves_count_the_plan_s_moves_and_its_routes_away():
    moves = np.zeros((3, 3), np.int64)
    moves[0, 2] = 5
    plan = HourPlan(routing=np.array([1, 1, 2]), moves=moves, illegal=0)
    drawn = moves_of(plan, 3)
    assert drawn[0, 2] == 5 and drawn[0, 1] == 1  # moved, and routed away
    assert drawn.sum() == 6  # zones routed to themselves stay
    assert moves_of(None, 3).sum() == 0
