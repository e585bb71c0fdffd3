"""The progress log: one line a week appended as training goes (``tail -f`` follows it, where
``weeks.csv`` is replaced whole each week), a resumed run marked, a finished rerun silent."""

from __future__ import annotations

from pathlib import Path

import pytest

from savmarl.cli import main
from savmarl.envs.core import EnvConfig
from savmarl.policies.config import LearnerConfig
from savmarl.policies.training import train
from savmarl.scenario import load_scenario

TINY3 = load_scenario(Path(__file__).resolve().parents[2] / "examples" / "tiny3")
CONFIG = LearnerConfig(weeks=3, episode_hours=6, eval_weeks=0, learning_starts=8, seed=2)
ENV = EnvConfig(k=2)


class Stop(Exception):
    """An interruption after a week's checkpoint."""


def test_each_week_is_one_line_appended_and_a_resume_is_marked(tmp_path):
    log, checkpoint = tmp_path / "progress.log", tmp_path / "checkpoint.pt"
    sizes = []

    def interrupt(record) -> None:
        sizes.append(log.stat().st_size)  # the line is in the file before the week ends
        raise Stop

    with pytest.raises(Stop):
        train(TINY3, CONFIG, env=ENV, checkpoint=checkpoint, on_week=interrupt, progress=log)
    first = log.read_text()
    assert sizes == [len(first.encode())] and first.count("\n") == 1
    assert first.startswith("week 1/3  cost $") and "loss no update yet  updates 0" in first

    train(TINY3, CONFIG, env=ENV, checkpoint=checkpoint, progress=log)
    lines = log.read_text().splitlines()
    assert log.read_text().startswith(first)  # appended, never rewritten
    assert lines[1] == "resumed after week 1 of 3"
    assert [line.split("  ")[0] for line in lines[2:]] == ["week 2/3", "week 3/3"]
    assert "no update yet" not in lines[-1]  # 18 steps: past learning_starts=8

    train(TINY3, CONFIG, env=ENV, checkpoint=checkpoint, progress=log)
    assert log.read_text().splitlines() == lines  # a finished run appends nothing


def test_savmarl_train_writes_its_progress_log(tmp_path):
    out = tmp_path / "run"
    args = ["train", "dqn", "--scenario", Path(__file__).resolve().parents[2] / "examples" /
            "tiny3", "--k", "2", "--weeks", "2", "--quiet", "--no-tensorboard", "--set",
            "learner.episode_hours=6", "--set", "learner.eval_weeks=0", "--out", out]  # fmt: skip
    assert main([str(a) for a in args]) == 0
    lines = (out / "progress.log").read_text().splitlines()
    assert [line.split("  ")[0] for line in lines] == ["week 1/2", "week 2/2"]
