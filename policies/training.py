"""Train a learner on the env, week by week, with atomic checkpoints that resume bit for bit."""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from savmarl.envs.core import METRICS_KEY, EnvConfig
from savmarl.envs.parallel import FleetParallelEnv, FleetPlannerParallelEnv
from savmarl.errors import ConfigError, SavmarlError
from savmarl.io import atomic_output, write_csv_atomic
from savmarl.policies.config import LearnerConfig
from savmarl.policies.learners import DQNLearner, ReinforceLearner, check_finite
from savmarl.scenario import Scenario
from savmarl.sim import EpisodeSummary, HourMetrics, summarize

CHECKPOINT_FORMAT = 1


@dataclass(frozen=True)
class WeekRecord:
    """One training week (episode): its reward and KPIs."""

    week: int
    reward: float
    """Sum of the env's hourly rewards over the week."""
    paper_reward: float
    total_cost: float
    wait_cost: float
    empty_cost: float
    parking_cost: float
    requests: int
    served: int
    abandoned: int
    mean_wait_min: float
    empty_km_share: float
    utilisation: float
    epsilon: float
    """DQN's exploration rate at the week's end (nan for REINFORCE)."""
    loss: float
    """The last update's loss (nan before the first update)."""

    @classmethod
    def from_summary(
        cls,
        week: int,
        reward: float,
        summary: EpisodeSummary,
        epsilon: float = float("nan"),
        loss: float = float("nan"),
    ) -> WeekRecord:
        """The record of a week from its summed reward and its KPIs."""
        return cls(
            week=week, reward=reward, paper_reward=summary.paper_reward,
            total_cost=summary.total_cost, wait_cost=summary.wait_cost,
            empty_cost=summary.empty_cost, parking_cost=summary.parking_cost,
            requests=summary.requests, served=summary.served, abandoned=summary.abandoned,
            mean_wait_min=summary.mean_wait_min, empty_km_share=summary.empty_km_share,
            utilisation=summary.utilisation, epsilon=epsilon, loss=loss,
        )  # fmt: skip


@dataclass(frozen=True)
class TrainResult:
    """The weeks trained so far and where the checkpoint is."""

    config: LearnerConfig
    weeks: list[WeekRecord]
    checkpoint: Path | None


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
        else:
            joint = {agent: int(a) for agent, a in zip(self.agents, actions, strict=True)}
        _, rewards, _, truncations, infos = self.env.step(joint)
        agent = self.agents[0]
        info = infos[agent]
        return self.env.state(), self._mask(infos), rewards[agent], truncations[agent], info

    def _mask(self, infos: dict) -> np.ndarray:
        if self.centralised:
            return np.stack(infos["planner"]["action_mask"])
        return np.stack([infos[agent]["action_mask"] for agent in self.agents])


def make_env(
    scenario: Scenario, config: LearnerConfig, env: EnvConfig | None = None
) -> FleetParallelEnv | FleetPlannerParallelEnv:
    """The planner env for the centralised learner, the zones-as-agents env otherwise.

    The learner decides the episode length and reads the mask from the info.
    """
    env_config = EnvConfig.build(env, mask_mode="info", episode_hours=config.episode_hours)
    if env_config.decision != "destination":
        raise ConfigError(
            "decision", env_config.decision, "'destination': the learners pick one choice a zone"
        )
    view = FleetPlannerParallelEnv if config.sharing == "centralised" else FleetParallelEnv
    return view(scenario, env_config)


def make_learner(n_zones: int, n_actions: int, config: LearnerConfig):
    """A fresh learner for ``config.algorithm``."""
    if config.device.startswith("cuda") and not torch.cuda.is_available():
        raise ConfigError("device", config.device, "'cpu': no CUDA device is available here")
    learner_class = ReinforceLearner if config.algorithm == "reinforce" else DQNLearner
    return learner_class(n_zones, n_actions, config)


def week_seed(run_seed: int, week: int) -> int:
    """The env seed of a training week: fixed by the run seed, whatever happened before."""
    return int(np.random.SeedSequence([run_seed, week]).generate_state(1)[0])


def train(
    scenario: Scenario,
    config: LearnerConfig,
    *,
    env: EnvConfig | None = None,
    checkpoint: str | os.PathLike | None = None,
    on_week: Callable[[WeekRecord], None] | None = None,
) -> TrainResult:
    """Train for ``config.weeks`` weeks on the env ``env``; resume from ``checkpoint`` if it
    exists.

    The checkpoint is rewritten atomically after every week, so an interrupted run resumes
    from its last completed week and ends with exactly the numbers of an uninterrupted one.
    """
    fleet_env = make_env(scenario, config, env)
    view = _PlannerView(fleet_env)
    n_zones, n_actions = fleet_env.core.n_zones, fleet_env.core.n_actions
    learner = make_learner(n_zones, n_actions, config)
    meta = {"scenario": scenario.name, **env_meta(fleet_env.config)}
    records: list[WeekRecord] = []
    path = Path(checkpoint) if checkpoint is not None else None
    if path is not None and path.exists():
        saved = load_checkpoint(path)
        _check_compatible(path, saved, config, meta)
        learner.load_state_dict(saved["learner"])
        records = [WeekRecord(**r) for r in saved["weeks"]]
    for week in range(len(records), config.weeks):
        state, mask = view.reset(week_seed(config.seed, week))
        hours: list[HourMetrics] = []
        total = 0.0
        over = False
        while not over:
            chosen = learner.act(state, mask)
            next_state, next_mask, hour_reward, over, info = view.step(chosen)
            check_finite(hour_reward, "the reward", learner.steps)
            learner.observe(state, mask, chosen, hour_reward, next_state, next_mask, over)
            hours.append(HourMetrics.from_dict(info[METRICS_KEY]))
            total += hour_reward
            state, mask = next_state, next_mask
        summary = summarize(hours, scenario.fleet_size)
        epsilon = learner.epsilon() if isinstance(learner, DQNLearner) else float("nan")
        record = WeekRecord.from_summary(week, total, summary, epsilon, learner.last_loss)
        records.append(record)
        if path is not None:
            save_checkpoint(path, config, meta, learner, records)
        if on_week is not None:
            on_week(record)
    return TrainResult(config, records, path)


def write_weeks_csv(path: str | os.PathLike, records: list[WeekRecord]) -> Path:
    """One row per training week, written atomically."""
    fields = [f.name for f in dataclasses.fields(WeekRecord)]
    rows = ([getattr(r, name) for name in fields] for r in records)
    return write_csv_atomic(path, fields, rows)


def save_checkpoint(
    path: Path, config: LearnerConfig, meta: dict[str, Any], learner, records: list[WeekRecord]
) -> None:
    """Write the whole training state to ``path`` atomically (temp file, then rename)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    payload = {
        "format": CHECKPOINT_FORMAT,
        "config": config.as_dict(),
        **meta,
        "n_zones": learner.n_zones,
        "n_actions": learner.n_actions,
        "learner": learner.state_dict(),
        "weeks": [dataclasses.asdict(r) for r in records],
    }
    with atomic_output(path) as temporary:
        torch.save(payload, temporary)


def load_checkpoint(path: str | os.PathLike) -> dict[str, Any]:
    """Read a checkpoint written by `save_checkpoint`; a bad file is one clear error."""
    path = Path(path)
    try:
        # our own files hold numpy generator states, which weights_only loading refuses
        saved = torch.load(path, map_location="cpu", weights_only=False)
    except FileNotFoundError:
        raise SavmarlError(f"checkpoint {path}: no such file") from None
    except Exception as error:  # torch raises many types for a damaged file
        raise SavmarlError(f"checkpoint {path}: unreadable ({type(error).__name__})") from None
    if not isinstance(saved, dict) or saved.get("format") != CHECKPOINT_FORMAT:
        raise SavmarlError(f"checkpoint {path}: not a savmarl checkpoint of format 1")
    return saved


def env_meta(config: EnvConfig) -> dict[str, Any]:
    """The env options a checkpoint records: those that change what is learnt."""
    options = config.as_dict()
    return {name: options[name] for name in ("actions", "k", "reward", "start_hour")}


def _check_compatible(
    path: Path, saved: dict[str, Any], config: LearnerConfig, meta: dict[str, Any]
) -> None:
    """A checkpoint resumes only the run that wrote it: same config, scenario and actions."""
    old = saved["config"]
    new = config.as_dict()
    for key in sorted(set(old) | set(new)):
        if old.get(key) != new.get(key):
            raise ConfigError(
                f"{key} (resuming {path})", new.get(key), f"{old.get(key)!r}, as when it was made"
            )
    defaults = EnvConfig().as_dict()
    for key, value in meta.items():
        # an option a checkpoint does not record had its default when it was made
        before = saved.get(key, defaults.get(key))
        if before != value:
            raise ConfigError(f"{key} (resuming {path})", value, f"{before!r}")
