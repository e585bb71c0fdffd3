"""TensorBoard event files of `savmarl train`: TensorBoard's own reader finds the documented
tags, a resumed run repeats no week, and logging changes no result."""

from __future__ import annotations

import pytest

from savmarl.cli import main

pytest.importorskip("tensorboard")
from tensorboard.backend.event_processing import event_accumulator  # noqa: E402

# two 6-hour weeks on atlanta21, an evaluation of one 6-hour week after each
RUN = ["train", "dqn", "--seed", "1", "--quiet", "--set", "learner.episode_hours=6",
       "--set", "learner.eval_weeks=1", "--set", "learner.eval_every=1",
       "--set", "learner.learning_starts=2", "--set", "learner.batch_size=4"]  # fmt: skip
TAGS = {
    "train/total_cost", "train/paper_reward", "train/reward", "train/wait_cost",
    "train/empty_cost", "train/parking_cost", "train/mean_wait_min", "learner/epsilon",
    "learner/loss", "learner/grad_norm", "speed/steps_per_s", "eval/total_cost",
    "eval/relocations", "eval/week_0/total_cost",
}  # fmt: skip


def read_events(folder):
    """Every scalar of the run's event files, as {tag: [(step, value), ...]}, and the
    plugins' tags (hparams)."""
    scalars: dict[str, list] = {}
    plugins: set[str] = set()
    for path in sorted(folder.glob("events.out.tfevents.*")):
        events = event_accumulator.EventAccumulator(str(path), size_guidance={"scalars": 0})
        events.Reload()
        for tag in events.Tags()["scalars"]:
            scalars.setdefault(tag, []).extend((e.step, e.value) for e in events.Scalars(tag))
        try:
            plugins |= set(events.PluginTagToContent("hparams"))
        except KeyError:  # a run without hparams
            pass
    return scalars, plugins


def test_train_writes_the_documented_tags(tmp_path, capsys):
    whole = tmp_path / "whole"
    assert main([*RUN, "--weeks", "2", "--out", str(whole)]) == 0
    capsys.readouterr()
    scalars, plugins = read_events(whole / "tb")
    assert TAGS <= set(scalars), TAGS - set(scalars)
    assert [step for step, _ in scalars["train/total_cost"]] == [1, 2]
    assert [step for step, _ in scalars["eval/total_cost"]] == [1, 2]
    weeks = (whole / "weeks.csv").read_text().splitlines()[1:]
    assert [round(v) for _, v in scalars["train/total_cost"]] == [
        round(float(line.split(",")[3])) for line in weeks
    ]
    assert {"_hparams_/experiment", "_hparams_/session_start_info"} <= plugins
    assert "_hparams_/session_end_info" in plugins
    # a finished run run again logs nothing more
    assert main([*RUN, "--weeks", "2", "--out", str(whole)]) == 0
    again, _ = read_events(whole / "tb")
    assert [step for step, _ in again["train/total_cost"]] == [1, 2]


def test_no_tensorboard_writes_none_and_the_same_results(tmp_path, capsys):
    logged, quiet = tmp_path / "logged", tmp_path / "quiet"
    assert main([*RUN, "--weeks", "1", "--out", str(logged)]) == 0
    assert main([*RUN, "--weeks", "1", "--no-tensorboard", "--out", str(quiet)]) == 0
    capsys.readouterr()
    assert not (quiet / "tb").exists()
    for name in ("weeks.csv", "evaluation.csv"):
        assert (logged / name).read_bytes() == (quiet / name).read_bytes()


class Stop(Exception):
    pass


def test_a_resumed_run_logs_each_week_once(tmp_path):
    from savmarl.policies.config import LearnerConfig
    from savmarl.policies.eventlog import TrainingLog
    from savmarl.policies.training import train
    from savmarl.scenario import load_scenario

    scenario = load_scenario("atlanta21")
    config = LearnerConfig(
        algorithm="dqn", weeks=3, seed=1, episode_hours=6, eval_weeks=0, learning_starts=2,
        batch_size=4,
    )  # fmt: skip
    checkpoint, folder = tmp_path / "checkpoint.pt", tmp_path / "tb"

    def stop_after(weeks):
        def on_week(record):
            if record.week + 1 == weeks:
                raise Stop

        return on_week

    # week 1 checkpointed by a process that logged nothing (stopped before its log)
    with pytest.raises(Stop):
        train(scenario, config, checkpoint=checkpoint, on_week=stop_after(1))
    log = TrainingLog(folder)
    with pytest.raises(Stop):  # week 1 caught up from the checkpoint, week 2 logged
        train(scenario, config, checkpoint=checkpoint, on_week=stop_after(2), log=log)
    log.close()
    log = TrainingLog(folder)
    result = train(scenario, config, checkpoint=checkpoint, log=log)
    log.close()
    scalars, _ = read_events(folder)
    assert [step for step, _ in scalars["train/total_cost"]] == [1, 2, 3]
    assert [v for _, v in scalars["train/total_cost"]] == pytest.approx(
        [r.total_cost for r in result.weeks]
    )


@pytest.mark.parametrize("text", ["", "{", '{"weeks": "3"}', '{"weeks": -1}', "[]"])
def test_an_unreadable_week_count_counts_none(tmp_path, text):
    from savmarl.policies.eventlog import LOGGED, TrainingLog

    (tmp_path / LOGGED).write_text(text)
    assert TrainingLog(tmp_path).logged == 0
    (tmp_path / LOGGED).write_text('{"weeks": 3}')
    assert TrainingLog(tmp_path).logged == 3
