"""`savmarl train` into a folder holding a run: the same run resumes, a changed one is refused."""

from __future__ import annotations

import json

import pytest

from savmarl.cli import main

# a short run: four 6-hour weeks on atlanta21, no evaluation
RUN = ["train", "dqn", "--weeks", "4", "--seed", "1", "--quiet", "--set", "learner.episode_hours=6",
       "--set", "learner.eval_weeks=0", "--set", "learner.learning_starts=2"]  # fmt: skip


@pytest.mark.parametrize(
    ("option", "setting"),
    [("move_parked", "env.move_parked=true"), ("start_hour", "env.start_hour=7")],
)
def test_a_run_with_a_changed_env_option_is_refused_and_its_files_kept(
    tmp_path, capsys, option, setting
):
    out = tmp_path / "run"
    assert main([*RUN, "--out", str(out)]) == 0
    first = capsys.readouterr().out
    files = {path.name: path.read_bytes() for path in out.iterdir() if path.is_file()}
    assert main([*RUN, "--out", str(out)]) == 0  # the same run: done, answered again
    assert capsys.readouterr().out.split(" in ")[0] == first.split(" in ")[0]

    assert main([*RUN, "--set", setting, "--out", str(out)]) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1, captured.err
    assert lines[0].startswith(f"savmarl train: error: env.{option} (resuming "), lines[0]
    assert "as when it was made" in lines[0]
    # config.json still describes the run the folder holds
    assert {p.name: p.read_bytes() for p in out.iterdir() if p.is_file()} == files
    assert (
        json.loads(files["config.json"])["env"][option]
        == {"move_parked": False, "start_hour": 0}[option]
    )
