"""Train a learner on the env, week by week, with atomic checkpoints that resume bit for bit."""

from __future__ import annotations

import math
import os
import time
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from savmarl.envs.core import EnvConfig
from savmarl.envs.parallel import FleetParallelEnv, FleetPlannerParallelEnv
from savmarl.io import append_line
from savmarl.policies.algorithms import ALGORITHMS
from savmarl.policies.checkpoint import (
    check_compatible,
    load_checkpoint,
    network_copy,
    restore_learner,
    run_meta,
    save_checkpoint,
    saved_evaluations,
    saved_weeks,
)
from savmarl.policies.config import LearnerConfig
from savmarl.policies.eventlog import TrainingLog, learner_stats
from savmarl.policies.factory import learner_for_env, make_env
from savmarl.policies.learning import check_finite
from savmarl.policies.records import EvalRecord, TrainResult, WeekRecord, has_fares, mean_cost
from savmarl.policies.seeds import evaluation_seed, training_seeds, validation_seeds, week_seed
from savmarl.scenario import Scenario
from savmarl.sim import HourMetrics, summarize


def warn_if_never_updates(config: LearnerConfig, episode_steps: int | None = None) -> None:
    """Warn (once, a `UserWarning`) when the run's ``learning_starts`` exceeds its env steps:
    a learner that waits for it would end as it started. ``episode_steps``: the env's steps
    per episode (default ``config.episode_hours``, the hourly steps of a week)."""
    hourly = episode_steps is None or episode_steps == config.episode_hours
    per_episode = config.episode_hours if episode_steps is None else episode_steps
    total = config.weeks * per_episode
    if "learning_starts" in ALGORITHMS[config.algorithm].section and config.learning_starts > total:
        length = f"{config.episode_hours} hours" if hourly else f"{per_episode} steps"
        warnings.warn(
            f"learner.learning_starts={config.learning_starts} exceeds the run's {total} env "
            f"steps ({config.weeks} weeks of {length}): the learner never updates its network",
            stacklevel=3,
        )


def evaluation_due(weeks_done: int, config: LearnerConfig) -> bool:
    """Whether a run evaluates after ``weeks_done`` training weeks: every ``eval_every`` weeks
    and after the last."""
    if config.eval_weeks == 0 and config.validation_weeks == 0:
        return False
    return weeks_done % config.eval_every == 0 or weeks_done == config.weeks


class _PlannerView:
    """The learner's view of an env: global state (3n,), mask (n, A), joint actions."""

    def __init__(self, env: FleetParallelEnv | FleetPlannerParallelEnv) -> None:
        self.env = env
        self.centralised = isinstance(env, FleetPlannerParallelEnv)
        self.agents = list(env.possible_agents)

    def reset(self, seed: int) -> tuple[np.ndarray, np.ndarray]:
        _, infos = self.env.reset(seed=seed)
        return self.env.state(), self._mask(infos)

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, float, bool, dict]:
        if self.centralised:
            joint = {"planner": actions}
        else:  # row i is zone i's action in the decision's form: an index, weights or a share
            joint = self.env.core.decision.agent_actions(self.agents, actions)
        _, rewards, _, truncations, infos = self.env.step(joint)
        agent = self.agents[0]
        info = infos[agent]
        return self.env.state(), self._mask(infos), rewards[agent], truncations[agent], info

    def _mask(self, infos: dict) -> np.ndarray:
        key = self.env.core.mask_key  # "choice_mask" under the Box decisions
        if self.centralised:
            return np.stack(infos["planner"][key])
        return np.stack([infos[agent][key] for agent in self.agents])


def train(
    scenario: Scenario,
    config: LearnerConfig,
    *,
    env: EnvConfig | None = None,
    checkpoint: str | os.PathLike | None = None,
    on_week: Callable[[WeekRecord], None] | None = None,
    log: TrainingLog | None = None,
    progress: str | os.PathLike | None = None,
) -> TrainResult:
    """Train for ``config.weeks`` weeks on the env ``env``; resume from ``checkpoint`` if it
    exists.

    ``log`` (a `TrainingLog`) is given each week's record and its learner's counters after
    the week's checkpoint: it reads what training computed and changes nothing of it.
    ``progress`` is a text file that gets one line a week, appended (`progress_line`), for
    people following the run with ``tail -f``; a resumed run says so there first.

    The checkpoint is rewritten atomically after every week, so an interrupted run resumes
    from its last completed week and ends with exactly the numbers of an uninterrupted one.
    """
    fleet_env = make_env(scenario, config, env)
    view = _PlannerView(fleet_env)
    learner = learner_for_env(fleet_env, config)
    warn_if_never_updates(config, fleet_env.config.steps_per_episode)
    meta = run_meta(scenario, fleet_env.config)
    fares = has_fares(scenario)  # the records carry revenue and profit only with fares
    records: list[WeekRecord] = []
    evaluations: list[EvalRecord] = []
    validations: list[EvalRecord] = []
    selected: dict[str, Any] | None = None  # the network of the best validation so far
    path = Path(checkpoint) if checkpoint is not None else None
    if path is not None and path.exists():
        saved = load_checkpoint(path)
        check_compatible(path, saved, config, meta)
        restore_learner(path, saved, learner)
        records = saved_weeks(path, saved)
        evaluations = saved_evaluations(path, saved)
        validations = saved_evaluations(path, saved, "validations")
        selected = saved.get("selected")
    validation = (
        validation_seeds(config.validation_weeks, training_seeds(config.seed, config.weeks))
        if config.validation_weeks
        else []
    )
    testing = [evaluation_seed(index) for index in range(config.eval_weeks)]
    if log is not None:
        log.catch_up(records, evaluations, validations, learner.steps)
    started = time.perf_counter()
    if progress is not None and records and len(records) < config.weeks:
        append_line(progress, f"resumed after week {len(records)} of {config.weeks}")
    for week in range(len(records), config.weeks):
        state, mask = view.reset(week_seed(config.seed, week))
        hours: list[HourMetrics] = []
        total = 0.0
        over = False
        while not over:
            chosen = learner.act(state, mask)
            next_state, next_mask, hour_reward, over, _ = view.step(chosen)
            check_finite(hour_reward, "the reward", learner.steps)
            learner.observe(state, mask, chosen, hour_reward, next_state, next_mask, over)
            hours.append(fleet_env.core.last_metrics)  # the info's metrics, not rebuilt
            total += hour_reward
            state, mask = next_state, next_mask
        summary = summarize(hours, scenario.fleet_size, fleet_env.config.step_minutes)
        record = WeekRecord.from_summary(
            week, total, summary, learner.exploration(), learner.last_loss, fares=fares
        )
        records.append(record)
        if evaluation_due(week + 1, config):
            evaluations += evaluate_learner(view, learner, scenario, week + 1, testing)
            if validation:
                played = evaluate_learner(view, learner, scenario, week + 1, validation)
                validations += played
                cost = mean_cost(played)
                # the first of equal costs stays: the earlier network is the simpler choice
                if selected is None or cost < selected["cost"]:
                    selected = {"after_week": week + 1, "cost": cost,
                                "network": network_copy(learner)}  # fmt: skip
        if path is not None:
            save_checkpoint(path, config, meta, learner, records, evaluations, validations,
                            selected)  # fmt: skip
        if log is not None:
            after = week + 1
            log.week(
                record,
                learner_stats(learner),
                [r for r in evaluations if r.after_week == after],
                [r for r in validations if r.after_week == after],
            )
        if progress is not None:
            append_line(progress, progress_line(record, config, learner, started))
        if on_week is not None:
            on_week(record)
    chosen = None if selected is None else selected["after_week"]
    return TrainResult(config, records, path, evaluations, validations, chosen)


def progress_line(record: WeekRecord, config: LearnerConfig, learner: Any, started: float) -> str:
    """A week's line of the progress log: its dollars first, the service, DQN's epsilon, the
    loss and the updates so far, and the seconds since this process began training."""
    updates = getattr(learner, "updates", None)
    loss = "no update yet" if updates == 0 else f"{record.loss:.4g}"
    return (
        f"week {record.week + 1}/{config.weeks}  cost ${record.total_cost:,.0f}  "
        f"study reward {record.paper_reward:.2f}  served {record.served}/{record.requests}  "
        f"mean wait {record.mean_wait_min:.1f} min  "
        + (f"epsilon {record.epsilon:.3g}  " if math.isfinite(record.epsilon) else "")
        + f"loss {loss}  updates {updates}  {time.perf_counter() - started:.1f} s"
    )


def evaluate_learner(
    view: _PlannerView, learner, scenario: Scenario, after_week: int, seeds: list[int]
) -> list[EvalRecord]:
    """Play the weeks of env ``seeds`` with the learner's greedy (DQN) or mode (REINFORCE)
    actions; a record's ``eval_week`` is its index in ``seeds``.

    Nothing of the learner changes: no step, no update, no draw from its generator, so the
    training that follows is the same as without the evaluation.
    """
    rows = []
    for index, seed in enumerate(seeds):
        state, mask = view.reset(seed)
        hours: list[HourMetrics] = []
        total = 0.0
        over = False
        while not over:
            state, mask, hour_reward, over, _ = view.step(learner.greedy(state, mask))
            hours.append(view.env.core.last_metrics)
            total += hour_reward
        summary = summarize(hours, scenario.fleet_size, view.env.config.step_minutes)
        rows.append(
            EvalRecord.from_summary(after_week, index, total, summary, fares=has_fares(scenario))
        )
    return rows


def check_resumable(
    path: str | os.PathLike,
    scenario: Scenario,
    config: LearnerConfig,
    env: EnvConfig | None = None,
) -> list[WeekRecord]:
    """The weeks an existing checkpoint at ``path`` holds, if `train` may resume it with these
    arguments (none if there is no checkpoint); otherwise the error `train` would raise.

    For callers that write files about the run (its ``config.json``) only once the resume is
    known to be allowed.
    """
    path = Path(path)
    # the env's own checks (--k beyond the zones, say) come before any file is written too
    fleet_env = make_env(scenario, config, env)
    if not path.exists():
        return []
    saved = load_checkpoint(path)
    check_compatible(path, saved, config, run_meta(scenario, fleet_env.config))
    restore_learner(path, saved, learner_for_env(fleet_env, config))
    return saved_weeks(path, saved)
