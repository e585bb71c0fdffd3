"""Train a learner on the env, week by week, with atomic checkpoints that resume bit for bit."""

from __future__ import annotations

import dataclasses
import os
import pickle
import re
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from savmarl.envs.core import EnvConfig
from savmarl.envs.parallel import FleetParallelEnv, FleetPlannerParallelEnv
from savmarl.envs.planner import stay_actions
from savmarl.errors import ConfigError, SavmarlError
from savmarl.io import atomic_output, make_folder, write_csv_atomic
from savmarl.policies.config import LearnerConfig
from savmarl.policies.learners import DQNLearner, ReinforceLearner, check_finite
from savmarl.policies.settings import LEARNING_ENV
from savmarl.scenario import Scenario
from savmarl.sim import EpisodeSummary, HourMetrics, summarize
from savmarl.validation import check_choice
from savmarl.vocabulary import OBSERVATIONS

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
class EvalRecord:
    """One evaluation week of a policy acting greedily (DQN) or by its mode (REINFORCE)."""

    after_week: int
    """Training weeks done when it was evaluated (a baseline's: its run's weeks)."""
    eval_week: int
    """Index of the evaluation week, 0..eval_weeks-1; its env seed is `evaluation_seed`."""
    total_cost: float
    """The week's dollars: waiting, empty driving and parking."""
    paper_reward: float
    """The week's sum of the study's hourly rewards."""
    reward: float
    """The week's sum of the env's hourly rewards (what the learner learns from)."""
    wait_cost: float
    empty_cost: float
    parking_cost: float
    requests: int
    served: int
    abandoned: int
    mean_wait_min: float
    empty_km: float
    empty_km_share: float
    utilisation: float
    relocations: int

    @classmethod
    def from_summary(
        cls, after_week: int, eval_week: int, reward: float, summary: EpisodeSummary
    ) -> EvalRecord:
        """The record of an evaluation week from its summed reward and its KPIs."""
        own = ("after_week", "eval_week", "reward")
        names = [f.name for f in dataclasses.fields(cls) if f.name not in own]
        return cls(
            after_week=after_week, eval_week=eval_week, reward=reward,
            **{name: getattr(summary, name) for name in names},
        )  # fmt: skip


EVAL_SEED_OFFSET = 2**32
"""Evaluation week i runs on env seed 2**32 + i. Training weeks' seeds (`week_seed`) are 32-bit
values, below 2**32, so no evaluation week is ever a training week, whatever the run seed; and
every run, learner or baseline, of any seed, is evaluated on the same weeks."""


def evaluation_seed(index: int) -> int:
    """The env seed of evaluation week ``index``: the same for every run."""
    return EVAL_SEED_OFFSET + int(index)


VALIDATION_STREAM = 0x5EED_E7A1
"""The first entropy word of the validation weeks' seeds (`validation_seeds`): a stream apart
from training's. Its values are below 2**32, so no validation week is an evaluation week."""


def training_seeds(run_seed: int, weeks: int) -> set[int]:
    """The env seeds of a run's training weeks."""
    return {week_seed(run_seed, week) for week in range(weeks)}


def validation_seeds(count: int, training: set[int]) -> list[int]:
    """``count`` env seeds from the validation stream, none of them in ``training``.

    The weeks a run chooses its checkpoint on (``validation_weeks``) and a tuning study
    chooses its settings on: never trained on, and never the evaluation weeks that report.
    """
    seeds: list[int] = []
    index = 0
    while len(seeds) < count:
        seed = int(np.random.SeedSequence([VALIDATION_STREAM, index]).generate_state(1)[0])
        if seed not in training:
            seeds.append(seed)
        index += 1
    return seeds


def evaluation_due(weeks_done: int, config: LearnerConfig) -> bool:
    """Whether a run evaluates after ``weeks_done`` training weeks: every ``eval_every`` weeks
    and after the last."""
    if config.eval_weeks == 0 and config.validation_weeks == 0:
        return False
    return weeks_done % config.eval_every == 0 or weeks_done == config.weeks


@dataclass(frozen=True)
class TrainResult:
    """The weeks trained so far, the evaluations and where the checkpoint is."""

    config: LearnerConfig
    weeks: list[WeekRecord]
    checkpoint: Path | None
    evaluations: list[EvalRecord] = dataclasses.field(default_factory=list)
    """Every evaluation week of every evaluation, in order."""
    validations: list[EvalRecord] = dataclasses.field(default_factory=list)
    """Every validation week of every evaluation, in order (none without ``validation_weeks``)."""
    selected_week: int | None = None
    """The training weeks done at the evaluation whose validation cost was lowest (None
    without validation weeks)."""

    def final_evaluation(self) -> list[EvalRecord]:
        """The evaluation after the last training week (empty if there is none)."""
        last = len(self.weeks)
        return [r for r in self.evaluations if r.after_week == last]

    @property
    def reported_week(self) -> int:
        """The training weeks done at the evaluation the run reports: the selected one, or
        the last."""
        return len(self.weeks) if self.selected_week is None else self.selected_week

    def reported_evaluation(self) -> list[EvalRecord]:
        """The evaluation the run reports: the one chosen on the validation weeks, or the
        final one without them."""
        return [r for r in self.evaluations if r.after_week == self.reported_week]


def mean_cost(records: list[EvalRecord]) -> float:
    """The mean weekly total cost of some evaluation weeks."""
    return float(np.mean([r.total_cost for r in records]))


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
        elif self.env.config.decision == "destination":
            joint = {agent: int(a) for agent, a in zip(self.agents, actions, strict=True)}
        else:  # weights over a zone's choices, or its desired share
            joint = dict(zip(self.agents, actions, strict=True))
        _, rewards, _, truncations, infos = self.env.step(joint)
        agent = self.agents[0]
        info = infos[agent]
        return self.env.state(), self._mask(infos), rewards[agent], truncations[agent], info

    def _mask(self, infos: dict) -> np.ndarray:
        key = self.env.core.mask_key  # "choice_mask" under the Box decisions
        if self.centralised:
            return np.stack(infos["planner"][key])
        return np.stack([infos[agent][key] for agent in self.agents])


def make_env(
    scenario: Scenario, config: LearnerConfig, env: EnvConfig | None = None
) -> FleetParallelEnv | FleetPlannerParallelEnv:
    """The planner env for the centralised learner, the zones-as-agents env otherwise.

    ``env`` None is `LEARNING_ENV`. The learner decides the episode length and reads the mask
    from the info.
    """
    env = LEARNING_ENV if env is None else env
    env_config = EnvConfig.build(env, mask_mode="info", episode_hours=config.episode_hours)
    if env_config.decision != "destination" and config.algorithm != "ppo":
        raise ConfigError(
            "decision", env_config.decision, "'destination': the learners pick one choice a zone "
            "(PPO also learns 'distribution' and 'rebalance')",
        )  # fmt: skip
    view = FleetPlannerParallelEnv if config.sharing == "centralised" else FleetParallelEnv
    return view(scenario, env_config)


def make_learner(
    n_zones: int,
    n_actions: int,
    config: LearnerConfig,
    state_dim: int | None = None,
    stay: np.ndarray | None = None,
    *,
    decision: str = "destination",
    scenario: Scenario | None = None,
):
    """A fresh learner for ``config.algorithm`` reading states of width ``state_dim``
    (default 3n, the study's observation; `savmarl.envs.planner.observation_size` gives it).

    ``stay`` is each zone's "stay" action index (`savmarl.envs.planner.stay_actions`; default
    0, as in a nearest-zones table), which ``start_from_stay`` favours at the start. PPO also
    needs the env's ``decision`` and, for its graph network, the ``scenario`` whose zone graph
    it passes messages over."""
    if config.device.startswith("cuda") and not torch.cuda.is_available():
        raise ConfigError("device", config.device, "'cpu': no CUDA device is available here")
    if config.algorithm in ("ppo", "vdn"):
        return _make_beyond_the_study(
            n_zones, n_actions, config, state_dim, stay, decision, scenario
        )
    learner_class = ReinforceLearner if config.algorithm == "reinforce" else DQNLearner
    return learner_class(n_zones, n_actions, config, state_dim, stay)


def _make_beyond_the_study(n_zones, n_actions, config, state_dim, stay, decision, scenario):
    """PPO (`savmarl.policies.ppo`) and VDN (`savmarl.policies.vdn`)."""
    if config.algorithm == "vdn":
        from savmarl.policies.vdn import VDNLearner

        return VDNLearner(n_zones, n_actions, config, state_dim, stay)
    from savmarl.policies.ppo import PPOLearner

    if state_dim is None:
        raise ConfigError("state_dim", None, "the length of the env's state, for PPO")
    adjacency = None
    if config.network == "graph":
        from savmarl.policies.graph import zone_adjacency

        if scenario is None:
            raise ConfigError("scenario", None, "the scenario whose zone graph PPO runs on")
        adjacency = zone_adjacency(scenario, config.graph_neighbours)
    return PPOLearner(
        n_zones, n_actions, config, state_dim=state_dim, decision=decision, adjacency=adjacency,
        stay=stay,
    )  # fmt: skip


def learner_for_env(fleet_env: FleetParallelEnv | FleetPlannerParallelEnv, config: LearnerConfig):
    """A fresh learner sized for ``fleet_env``: its zones, actions, state width, stays and
    decision (and its scenario, for the graph network)."""
    core = fleet_env.core
    return make_learner(
        core.n_zones, core.n_actions, config, int(np.prod(fleet_env.state_space.shape)),
        stay_actions(core.table), decision=fleet_env.config.decision, scenario=core.scenario,
    )  # fmt: skip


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
    learner = learner_for_env(fleet_env, config)
    meta = run_meta(scenario, fleet_env.config)
    records: list[WeekRecord] = []
    evaluations: list[EvalRecord] = []
    validations: list[EvalRecord] = []
    selected: dict[str, Any] | None = None  # the network of the best validation so far
    path = Path(checkpoint) if checkpoint is not None else None
    if path is not None and path.exists():
        saved = load_checkpoint(path)
        _check_compatible(path, saved, config, meta)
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
        summary = summarize(hours, scenario.fleet_size)
        epsilon = learner.epsilon() if isinstance(learner, DQNLearner) else float("nan")
        record = WeekRecord.from_summary(week, total, summary, epsilon, learner.last_loss)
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
        if on_week is not None:
            on_week(record)
    chosen = None if selected is None else selected["after_week"]
    return TrainResult(config, records, path, evaluations, validations, chosen)


def network_copy(learner) -> dict[str, torch.Tensor]:
    """A copy of the learner's acting network's weights, on the CPU."""
    return {name: tensor.detach().cpu().clone()
            for name, tensor in learner.network.state_dict().items()}  # fmt: skip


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
        summary = summarize(hours, scenario.fleet_size)
        rows.append(EvalRecord.from_summary(after_week, index, total, summary))
    return rows


def write_evaluations_csv(path: str | os.PathLike, records: list[EvalRecord]) -> Path:
    """One row per evaluation week, written atomically."""
    fields = [f.name for f in dataclasses.fields(EvalRecord)]
    rows = ([getattr(r, name) for name in fields] for r in records)
    return write_csv_atomic(path, fields, rows)


def write_weeks_csv(path: str | os.PathLike, records: list[WeekRecord]) -> Path:
    """One row per training week, written atomically."""
    fields = [f.name for f in dataclasses.fields(WeekRecord)]
    rows = ([getattr(r, name) for name in fields] for r in records)
    return write_csv_atomic(path, fields, rows)


def save_checkpoint(
    path: Path,
    config: LearnerConfig,
    meta: dict[str, Any],
    learner,
    records: list[WeekRecord],
    evaluations: list[EvalRecord] = (),
    validations: list[EvalRecord] = (),
    selected: dict[str, Any] | None = None,
) -> None:
    """Write the whole training state to ``path`` atomically (temp file, then rename).

    ``selected`` is the network chosen on the validation weeks so far: its ``after_week``,
    ``cost`` and ``network`` weights."""
    make_folder(path.parent)
    payload = {
        "format": CHECKPOINT_FORMAT,
        "config": config.as_dict(),
        **meta,
        "n_zones": learner.n_zones,
        "n_actions": learner.n_actions,
        "learner": learner.state_dict(),
        "weeks": [dataclasses.asdict(r) for r in records],
        "evaluations": [dataclasses.asdict(r) for r in evaluations],
    }
    if validations:  # absent, as in checkpoints from before validation weeks, without them
        payload["validations"] = [dataclasses.asdict(r) for r in validations]
    if selected is not None:
        payload["selected"] = selected
    with atomic_output(path) as temporary:
        try:
            torch.save(payload, temporary)
        except RuntimeError as error:  # torch reports a full disk as a RuntimeError
            raise SavmarlError(
                f"checkpoint {path}: could not be written ({error_cause(error, 'write failed')}); "
                "is the disk full?"
            ) from None


CHECKPOINT_KEYS = ("format", "config", "scenario", "n_zones", "n_actions", "learner", "weeks")
"""The keys every checkpoint holds (it may hold the env options of `env_meta`, the
scenario's ``scenario_sha256``, the ``evaluations``, the ``validations`` and the ``selected``
network too)."""

CHECKPOINT_GLOBALS = (
    np._core.multiarray._reconstruct,
    # the same function as numpy 1 names it, in checkpoints written under numpy 1
    (np._core.multiarray._reconstruct, "numpy.core.multiarray._reconstruct"),
    np.ndarray,
    np.dtype,
    np.dtypes.Float32DType,
    np.dtypes.Float64DType,
    np.dtypes.Int64DType,
    np.dtypes.Int8DType,
)
"""The only Python objects besides tensors and plain data a checkpoint may hold: the numpy
arrays of checkpoints written before replay buffers were saved as tensors. Anything else (a
planted ``__reduce__`` payload, say) is refused by torch's weights-only unpickler unrun."""


def load_checkpoint(path: str | os.PathLike) -> dict[str, Any]:
    """Read a checkpoint written by `save_checkpoint`; a bad file is one clear error.

    The file is read with torch's weights-only unpickler, which builds tensors, plain
    containers and numbers and the numpy types of `CHECKPOINT_GLOBALS`, and refuses to call
    anything else: a checkpoint from elsewhere cannot run code. Its keys and their types are
    checked here; `restore_learner` checks the shapes and that every weight is finite.
    """
    path = Path(path)
    try:
        with torch.serialization.safe_globals(list(CHECKPOINT_GLOBALS)):
            saved = torch.load(path, map_location="cpu", weights_only=True)
    except FileNotFoundError:
        raise SavmarlError(f"checkpoint {path}: no such file") from None
    except IsADirectoryError:
        raise SavmarlError(f"checkpoint {path}: a folder, not a checkpoint file") from None
    except OSError as error:
        raise SavmarlError(f"checkpoint {path}: {error.strerror or error}") from None
    except pickle.UnpicklingError as error:
        found = re.search(r"Unsupported global: GLOBAL ([\w.]+)", str(error))
        if found is None:
            raise SavmarlError(f"checkpoint {path}: unreadable (UnpicklingError)") from None
        raise SavmarlError(
            f"checkpoint {path}: refused: it holds the Python object {found.group(1)}, which "
            "could run code on loading; savmarl loads only tensors and plain data"
        ) from None
    except Exception as error:  # torch raises many types for a damaged file
        raise SavmarlError(f"checkpoint {path}: unreadable ({type(error).__name__})") from None
    if not isinstance(saved, dict) or saved.get("format") != CHECKPOINT_FORMAT:
        raise SavmarlError(f"checkpoint {path}: not a savmarl checkpoint of format 1")
    _check_structure(path, saved)
    return saved


def _check_structure(path: Path, saved: dict[str, Any]) -> None:
    """Every key a checkpoint needs, with the type it needs, before anything reads it."""

    def need(where: dict, key: str, kind: type | tuple[type, ...], label: str) -> Any:
        if key not in where:
            raise SavmarlError(f"checkpoint {path}: missing {label}")
        value = where[key]
        if not isinstance(value, kind) or isinstance(value, bool) and kind is int:
            raise SavmarlError(f"checkpoint {path}: {label} is a {type(value).__name__}")
        return value

    for key in CHECKPOINT_KEYS:
        kind = {"config": dict, "scenario": str, "learner": dict, "weeks": list}.get(key, int)
        need(saved, key, kind, f"key {key!r}")
    learner = saved["learner"]
    for key, kind in (("network", dict), ("optimizer", dict), ("rng", dict), ("steps", int),
                      ("updates", int)):  # fmt: skip
        need(learner, key, kind, f"key 'learner.{key}'")
    for name, tensor in learner["network"].items():
        if not isinstance(tensor, torch.Tensor):
            raise SavmarlError(f"checkpoint {path}: weight {name} is not a tensor")
    names = {f.name for f in dataclasses.fields(WeekRecord)}
    for week, record in enumerate(saved["weeks"]):
        if not isinstance(record, dict) or set(record) != names:
            raise SavmarlError(f"checkpoint {path}: week {week} is not a week record")
    names = {f.name for f in dataclasses.fields(EvalRecord)}
    for key in ("evaluations", "validations"):
        rows = saved.get(key, [])
        if not isinstance(rows, list):
            raise SavmarlError(f"checkpoint {path}: key {key!r} is a {type(rows).__name__}")
        for row, record in enumerate(rows):
            if not isinstance(record, dict) or set(record) != names:
                raise SavmarlError(f"checkpoint {path}: {key} row {row} is not a record")
    if "selected" in saved:
        selected = need(saved, "selected", dict, "key 'selected'")
        need(selected, "after_week", int, "key 'selected.after_week'")
        need(selected, "cost", float, "key 'selected.cost'")
        for name, tensor in need(selected, "network", dict, "key 'selected.network'").items():
            if not isinstance(tensor, torch.Tensor):
                raise SavmarlError(f"checkpoint {path}: selected weight {name} is not a tensor")


def restore_learner(path: str | os.PathLike, saved: dict[str, Any], learner) -> None:
    """Load a checkpoint's learner state into ``learner``, checking that it fits.

    Wrong shapes, a missing tensor or a NaN or infinite weight are one `SavmarlError` naming
    the file: such a network would act on garbage without a word.
    """
    state = saved["learner"]
    for group in ("network", "target", "value"):
        check_finite_weights(path, group, state.get(group) or {})
    try:
        learner.load_state_dict(state)
    except (RuntimeError, KeyError, ValueError, TypeError, IndexError) as error:
        raise SavmarlError(
            f"checkpoint {path}: does not fit this learner ({error_cause(error)})"
        ) from None


def check_finite_weights(path: str | os.PathLike, group: str, weights: dict[str, Any]) -> None:
    """A NaN or infinite weight among a checkpoint's ``group`` is one `SavmarlError`."""
    for name, tensor in weights.items():
        if isinstance(tensor, torch.Tensor) and tensor.is_floating_point():
            if not torch.isfinite(tensor).all():
                raise SavmarlError(
                    f"checkpoint {path}: weight {group}.{name} holds NaN or infinite values"
                )


def error_cause(error: Exception, default: str | None = None) -> str:
    """The first line of an error's message, cut for a one-line message (``default``, or the
    error's type, where it has none)."""
    text = str(error).strip()
    cause = text.splitlines()[0] if text else default or type(error).__name__
    return short_text(cause)


def saved_weeks(path: str | os.PathLike, saved: dict[str, Any]) -> list[WeekRecord]:
    """The week records of a checkpoint."""
    try:
        return [WeekRecord(**r) for r in saved["weeks"]]
    except TypeError as error:
        raise SavmarlError(f"checkpoint {path}: a week record is damaged ({error})") from None


def saved_evaluations(
    path: str | os.PathLike, saved: dict[str, Any], key: str = "evaluations"
) -> list[EvalRecord]:
    """The evaluation records of a checkpoint, or with ``key="validations"`` its validation
    records (none in one written before either)."""
    try:
        return [EvalRecord(**r) for r in saved.get(key, [])]
    except TypeError as error:
        raise SavmarlError(f"checkpoint {path}: an evaluation is damaged ({error})") from None


def use_selected_network(path: str | os.PathLike, saved: dict[str, Any], learner) -> None:
    """Make a restored learner act with the network its run chose on the validation weeks,
    where the checkpoint holds one (its training state stays the last week's)."""
    selected = saved.get("selected")
    if selected is None:
        return
    check_finite_weights(path, "selected", selected["network"])
    try:
        learner.network.load_state_dict(selected["network"])
    except (RuntimeError, KeyError) as error:
        raise SavmarlError(
            f"checkpoint {path}: its selected network does not fit ({error_cause(error)})"
        ) from None


def saved_observation(saved: dict[str, Any]) -> str:
    """The observation a checkpoint's network learnt from, which a policy playing it runs the
    env in (`savmarl.envs.rollout.policy_env_config`); checkpoints that do not record it had
    the study's."""
    observation = saved.get("observation", "study")
    check_choice("observation", observation, OBSERVATIONS)
    return observation


def short_text(text: str, limit: int = 160) -> str:
    """``text`` cut to ``limit`` characters for a one-line message."""
    return text if len(text) <= limit else text[: limit - 3] + "..."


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
    if not path.exists():
        return []
    saved = load_checkpoint(path)
    fleet_env = make_env(scenario, config, env)
    _check_compatible(path, saved, config, run_meta(scenario, fleet_env.config))
    restore_learner(path, saved, learner_for_env(fleet_env, config))
    return saved_weeks(path, saved)


def run_meta(scenario: Scenario, env: EnvConfig) -> dict[str, Any]:
    """What a checkpoint records about the run besides its config: the scenario's name and
    content digest, and the env options that change what is learnt."""
    return {
        "scenario": scenario.name,
        "scenario_sha256": scenario.content_digest(),
        **env_meta(env),
    }


def env_meta(config: EnvConfig) -> dict[str, Any]:
    """The env options a checkpoint records: those that change what is learnt."""
    options = config.as_dict()
    # "decision" came with PPO; a checkpoint without it was trained on "destination"
    names = ("actions", "k", "reward", "observation", "start_hour", "decision")
    return {name: options[name] for name in names}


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
    digest = meta.get("scenario_sha256")
    before = saved.get("scenario_sha256")
    # a checkpoint from before digests were recorded is checked by the scenario's name only
    if digest is not None and before is not None and before != digest:
        raise SavmarlError(
            f"checkpoint {path}: made on other scenario content (digest {before[:12]}, the "
            f"scenario {meta.get('scenario')!r} now has {digest[:12]}): the scenario changed "
            "since; restore it, or train into a new folder"
        )
    for key, value in meta.items():
        if key == "scenario_sha256":
            continue
        # an option a checkpoint does not record had its default when it was made
        before = saved.get(key, defaults.get(key))
        if before != value:
            raise ConfigError(f"{key} (resuming {path})", value, f"{before!r}")
