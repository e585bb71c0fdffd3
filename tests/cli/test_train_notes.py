"""``savmarl train``'s notes: a run too short to reach ``learning_starts`` says so, once."""

from __future__ import annotations

import warnings

import pytest

from savmarl.cli import main
from savmarl.policies.config import LearnerConfig
from savmarl.policies.training import warn_if_never_updates

SHORT = ["train", "dqn", "--weeks", "1", "--quiet", "--no-tensorboard", "--set",
         "learner.episode_hours=6", "--set", "learner.eval_weeks=0"]  # fmt: skip


def test_a_run_shorter_than_learning_starts_notes_it_once(tmp_path, capsys):
    assert main([*SHORT, "--set", "learner.learning_starts=7", "--out", str(tmp_path / "a")]) == 0
    notes = [line for line in capsys.readouterr().err.splitlines() if "note:" in line]
    assert len(notes) == 1, notes
    assert notes[0].startswith("savmarl train: note: learner.learning_starts=7 exceeds")


def test_a_run_that_reaches_learning_starts_or_has_none_is_quiet():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        warn_if_never_updates(LearnerConfig(weeks=1, episode_hours=6, learning_starts=6))
        warn_if_never_updates(
            LearnerConfig(algorithm="ppo", weeks=1, episode_hours=6, learning_starts=7)
        )
    with pytest.warns(UserWarning, match="never updates"):
        warn_if_never_updates(LearnerConfig(weeks=1, episode_hours=6, learning_starts=7))
