"""Hyperparameter search for one learner with Optuna: TPE sampling, median pruning.

Recipe: each trial draws a configuration from the algorithm's search space (its registry
entry's ``search_space``, documented in docs/learners.md), trains it on the scenario for
``weeks`` weeks, and every
``eval_every`` weeks and at the end evaluates the greedy (mode) policy on ``eval_weeks``
tuning weeks from the validation stream (`policies.seeds.validation_seeds`), whose env
seeds never occur among the trial's training weeks nor among the evaluation weeks. The objective
is the mean weekly total cost in dollars of the last evaluation (lower is better); each
evaluation is reported to Optuna's median pruner, which stops a trial whose cost is worse than
the median of the earlier trials at the same week.

    savmarl tune ppo --scenario atlanta21 --trials 30 --out runs/tune-ppo [--weeks 20]

``--out`` receives ``study.db`` (the Optuna study in SQLite: running the same command again
resumes it, retrying a trial an interruption cut short), ``trials/<number>/`` (each trial's
checkpoint and weeks), ``best.toml`` (the best configuration as ``[learner]`` keys that
`LearnerConfig` takes, plus ``[env]`` keys where the study ran on non-default env options),
``trials.csv`` and ``trials.png``.
"""

from __future__ import annotations

import contextlib
import csv
import math
import os
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from savmarl.envs.core import EnvConfig
from savmarl.envs.parallel import FleetPlannerParallelEnv
from savmarl.envs.planner import action_table
from savmarl.envs.rollout import play_episode, policy_env_config
from savmarl.errors import ConfigError, SavmarlError, error_cause
from savmarl.experiments.common import scenario_key
from savmarl.io import (
    atomic_output,
    bounded_lines,
    check_regular_file,
    locked_folder,
    make_folder,
    remove_stale_temporaries,
    write_csv_atomic,
    write_text_atomic,
)
from savmarl.policies.algorithms import ALGORITHM_NAMES, ALGORITHMS, check_supported
from savmarl.policies.settings import LEARNING_ENV
from savmarl.scenario import Scenario, load_scenario
from savmarl.sim import summarize
from savmarl.validation import check_choice, check_integer
from savmarl.vocabulary import (
    ACTION_KINDS,
    BACKENDS,
    DECISIONS,
    NETWORKS,
    OBSERVATIONS,
    REWARDS,
    SHARING,
)

STUDY_FILE = "study.db"
BEST_FILE = "best.toml"
SETTINGS_BEFORE_RECORDED = {"observation": "study", "reward": "paper"}
"""What the studies made before a study recorded these settings ran on: the env's defaults,
the study's observation and reward."""


def suggest(trial, space: dict[str, tuple]) -> dict[str, Any]:
    """A `LearnerConfig`'s tuned fields drawn by an Optuna trial from ``space``."""
    values: dict[str, Any] = {}
    for name, spec in space.items():
        if spec[0] == "float":
            values[name] = trial.suggest_float(name, spec[1], spec[2], log=spec[3])
        elif spec[0] == "int":
            values[name] = trial.suggest_int(name, spec[1], spec[2], log=spec[3])
        else:
            values[name] = trial.suggest_categorical(name, list(spec[1]))
    return as_config_values(values)


def as_config_values(params: dict[str, Any]) -> dict[str, Any]:
    """Optuna's parameters as `LearnerConfig` values (``hidden`` text to a tuple)."""
    values = dict(params)
    if isinstance(values.get("hidden"), str):
        values["hidden"] = tuple(int(part) for part in values["hidden"].split(","))
    return values


# ---------------------------------------------------------------- options
@dataclass(frozen=True)
class TuneArgs:
    """What ``savmarl tune`` takes; the study's settings are fixed when it is created."""

    algorithm: str
    out: str
    scenario: str = "atlanta21"
    trials: int = 20
    """Trials to finish in all (completed or pruned); a resumed study runs only the rest."""
    weeks: int = 20
    """Training weeks of each trial."""
    seed: int = 0
    """The training seed of every trial, and the TPE sampler's seed."""
    sharing: str = "centralised"
    network: str = "mlp"
    decision: str = "destination"
    actions: str = "nearest"
    k: int = 4
    observation: str = LEARNING_ENV.observation
    """What the trials' learners see: as `savmarl train`, the extended observation."""
    reward: str = LEARNING_ENV.reward
    """What the trials' learners learn from: as `savmarl train`, the hour's dollars per SAV."""
    eval_every: int = 5
    """Weeks between evaluations (each one a pruning step); the last week is always one."""
    eval_weeks: int = 2
    """Evaluation weeks per evaluation."""
    backend: str = "local"
    workers: int = 1
    """Trials at a time with the ray backend (the local backend runs one)."""
    address: str | None = None
    progress: bool = True
    tensorboard: bool = True
    """Event files of each trial in ``OUT/tb/<trial>/``, its tuned values as hparams."""
    extra: dict[str, Any] = field(default_factory=dict)
    """Fixed `LearnerConfig` values for every trial, besides the tuned ones."""

    def __post_init__(self) -> None:
        check_choice("algorithm", self.algorithm, ALGORITHM_NAMES)
        check_choice("sharing", self.sharing, SHARING)
        check_choice("network", self.network, NETWORKS)
        check_choice("decision", self.decision, DECISIONS)
        check_choice("backend", self.backend, BACKENDS)
        check_choice("actions", self.actions, ACTION_KINDS)
        check_choice("observation", self.observation, OBSERVATIONS)
        check_choice("reward", self.reward, REWARDS)
        check_integer("k", self.k, 1)
        for name in ("trials", "weeks", "eval_every", "eval_weeks", "workers"):
            check_integer(name, getattr(self, name), 1)
        check_integer("seed", self.seed, 0)
        check_supported(
            self.algorithm, decision=self.decision, sharing=self.sharing, network=self.network
        )
        if self.backend == "local" and self.workers != 1:
            raise ConfigError("workers", self.workers, "1 with --backend local")
        if self.address is not None and self.backend != "ray":
            raise ConfigError("address", self.address, "no address unless --backend ray")
        for name in ("algorithm", "sharing", "network", "weeks", "seed"):
            if name in self.extra:
                raise ConfigError(f"set {name}", self.extra[name], f"the --{name} option")
        object.__setattr__(self, "scenario", scenario_key(self.scenario))
        # the fixed part must be a valid configuration before any trial starts
        self.config({})

    @property
    def env(self) -> EnvConfig:
        """The env every trial trains and is evaluated on: `savmarl train`'s, with this
        tuning study's options."""
        return LEARNING_ENV.replace(
            actions=self.actions, k=self.k, decision=self.decision,
            observation=self.observation, reward=self.reward,
        )  # fmt: skip

    def config(self, tuned: dict[str, Any]):
        """The `LearnerConfig` of a trial with the ``tuned`` values."""
        from savmarl.policies.config import LearnerConfig

        fixed = {"algorithm": self.algorithm, "sharing": self.sharing, "weeks": self.weeks}
        fixed["seed"] = self.seed
        if self.network != "mlp":
            fixed["network"] = self.network
        return LearnerConfig(**{**fixed, **self.extra, **tuned})

    def settings(self) -> dict[str, Any]:
        """What a resumed study must share with the one that made it."""
        return {
            "algorithm": self.algorithm, "scenario": self.scenario, "weeks": self.weeks,
            "seed": self.seed, "sharing": self.sharing, "network": self.network,
            "decision": self.decision, "actions": self.actions, "k": self.k,
            "observation": self.observation, "reward": self.reward,
            "eval_every": self.eval_every,
            "eval_weeks": self.eval_weeks, "extra": {k: _plain(v) for k, v in self.extra.items()},
        }  # fmt: skip


def _plain(value: Any) -> Any:
    return list(value) if isinstance(value, tuple) else value


# ---------------------------------------------------------------- evaluation
def evaluation_cost(
    scenario: Scenario, algorithm: str, checkpoint: Path, env: EnvConfig, seeds: list[int]
) -> float:
    """Mean weekly total cost ($) of a checkpoint's greedy policy on the weeks of ``seeds``.

    One function, so that tuning can move to another evaluation without touching the study.
    """
    from savmarl.policies import PolicyContext, make_policy

    table = action_table(scenario, env.actions, env.k)
    context = PolicyContext(scenario, table, str(checkpoint), step_minutes=env.step_minutes)
    policy = make_policy(algorithm, context)
    # the env's own episode: a week of its steps, or its episode_steps
    planner = FleetPlannerParallelEnv(scenario, policy_env_config(policy, env, None))
    costs = []
    for seed in seeds:
        episode = play_episode(planner, policy, seed, 0)  # greedy: its own seed is unused
        summary = summarize(episode.hours, scenario.fleet_size, env.step_minutes)
        costs.append(summary.total_cost)
    return float(np.mean(costs))


# ---------------------------------------------------------------- the study
def _optuna():
    try:
        import optuna
    except ImportError:
        raise SavmarlError("savmarl tune needs Optuna: pip install optuna") from None
    # a failed trial is reported by savmarl in one line; optuna would log its traceback first
    optuna.logging.set_verbosity(optuna.logging.ERROR)
    return optuna


def storage_url(out: Path) -> str:
    """The SQLite URL of the study under ``out``."""
    return f"sqlite:///{(out / STUDY_FILE).resolve()}"


def _storage(optuna, out: Path):
    # several workers may write at once: wait for SQLite's lock rather than fail
    return optuna.storages.RDBStorage(
        storage_url(out), engine_kwargs={"connect_args": {"timeout": 120}}
    )


def _sampler(optuna, seed: int):
    return optuna.samplers.TPESampler(seed=seed)


def _pruner(optuna):
    return optuna.pruners.MedianPruner(n_startup_trials=3, n_warmup_steps=0)


TUNE_METRIC = "tune/cost"
"""The tag of a trial's tuning cost (its pruning value) in its event files."""


def make_objective(args: TuneArgs, out: Path) -> Callable:
    """The objective of one trial: train, evaluate, report, maybe prune; the last cost."""
    optuna = _optuna()
    from savmarl.policies.eventlog import TrainingLog
    from savmarl.policies.learning import TrainingError
    from savmarl.policies.records import has_fares, write_weeks_csv
    from savmarl.policies.seeds import training_seeds, validation_seeds
    from savmarl.policies.training import train

    scenario = load_scenario(args.scenario)
    # a value the user fixed is not searched
    space = {
        k: v for k, v in ALGORITHMS[args.algorithm].search_space.items() if k not in args.extra
    }
    # the tuning weeks: the validation stream's, never a training or an evaluation week
    seeds = validation_seeds(args.eval_weeks, training_seeds(args.seed, args.weeks))

    def objective(trial) -> float:
        tuned = suggest(trial, space)
        try:
            config = args.config(tuned)
        except ConfigError as error:  # a space that draws an invalid value is a bug
            raise SavmarlError(f"tune: trial {trial.number} drew {error}") from None
        folder = make_folder(out / "trials" / str(trial.number))
        checkpoint = folder / "checkpoint.pt"
        records: list = []
        last = [math.nan]

        def on_week(record) -> None:
            records.append(record)
            write_weeks_csv(folder / "weeks.csv", records, fares=has_fares(scenario))
            week = record.week + 1
            if week % args.eval_every == 0 or week == args.weeks:
                cost = evaluation_cost(scenario, args.algorithm, checkpoint, args.env, seeds)
                last[0] = cost
                if log is not None:
                    log.scalar(TUNE_METRIC, cost, week)
                trial.report(cost, step=week)
                if week < args.weeks and trial.should_prune():
                    raise optuna.TrialPruned(f"pruned at week {week}: ${cost:,.0f} a week")

        log = None
        if args.tensorboard:  # the hparams: the tuned values first, then the whole config
            hparams = {"trial": trial.number, "tuned": tuned, "learner": config.as_dict()}
            log = TrainingLog(out / "tb" / str(trial.number), hparams, metric=TUNE_METRIC)
        try:
            train(scenario, config, env=args.env, checkpoint=checkpoint, on_week=on_week, log=log)
        except TrainingError as error:
            trial.set_user_attr("error", str(error))
            raise
        finally:
            if log is not None:
                log.close(last[0])
        return last[0]

    return objective


SQLITE_MAGIC = b"SQLite format 3\x00"
"""The first 16 bytes of every SQLite database file."""


def check_study_file(out: Path) -> None:
    """Refuse a ``study.db`` that is no SQLite database (random bytes, a text file, a folder, a
    FIFO) before Optuna opens it; an absent one is made by the study."""
    path = out / STUDY_FILE
    if not os.path.lexists(path):
        return
    if path.is_symlink():
        raise SavmarlError(f"{path}: a symbolic link, not the study's own file")
    try:
        check_regular_file(path, "study")
    except IsADirectoryError:
        raise SavmarlError(f"{path}: a folder, not an Optuna study (SQLite file)") from None
    with open(path, "rb") as handle:
        head = handle.read(100)
    if head and (len(head) < 100 or not head.startswith(SQLITE_MAGIC)):
        raise SavmarlError(
            f"{path}: not an Optuna study (not an SQLite database); move it away or choose "
            "another --out"
        )


@contextlib.contextmanager
def study_errors(out: Path) -> Iterator[None]:
    """The database's own errors (a damaged or truncated ``study.db``, a full disk at any
    point) as one `SavmarlError` naming the file, not a traceback from SQLAlchemy."""
    try:
        yield
    except SavmarlError:
        raise
    except Exception as error:
        kind = type(error)
        if not kind.__module__.startswith(("sqlalchemy", "optuna.exceptions", "sqlite3")):
            raise
        cause = error_cause(getattr(error, "orig", None) or error)
        raise SavmarlError(
            f"{out / STUDY_FILE}: the study could not be read or written ({cause}); is the "
            "file damaged or the disk full?"
        ) from None


def _open_study(optuna, args: TuneArgs, out: Path):
    check_study_file(out)
    storage = _storage(optuna, out)
    name = f"savmarl-{args.algorithm}"
    others = sorted(
        other for other in optuna.get_all_study_names(storage) if other != name
    )  # one study a folder: a trial folder of another algorithm would be resumed otherwise
    if others:
        raise ConfigError(
            f"--out {out}", args.algorithm, f"the algorithm of the study it holds "
            f"({others[0].removeprefix('savmarl-')}); tune {args.algorithm} into another folder",
        )  # fmt: skip
    study = optuna.create_study(
        storage=storage, sampler=_sampler(optuna, args.seed),
        pruner=_pruner(optuna), study_name=name, direction="minimize",
        load_if_exists=True,
    )  # fmt: skip
    settings = args.settings()
    # the scenario's content, not only its path: an edited folder is another study
    settings["scenario_sha256"] = load_scenario(args.scenario).content_digest()
    before = study.user_attrs.get("settings")
    if before is None:
        study.set_user_attr("settings", settings)
    else:
        for key in sorted(settings):
            if key == "scenario_sha256" and key not in before:
                continue  # a study from before digests were recorded: checked by path only
            made = before.get(key, SETTINGS_BEFORE_RECORDED.get(key))
            if made != settings[key]:
                raise ConfigError(
                    f"{key} (resuming {out / STUDY_FILE})", settings[key],
                    f"{made!r}, as when the study was made",
                )  # fmt: skip
    return study


def _finished(study, optuna) -> int:
    """Trials that count towards ``--trials``: completed, pruned, or failed by training."""
    states = optuna.trial.TrialState
    return sum(
        t.state in (states.COMPLETE, states.PRUNED)
        or (t.state == states.FAIL and "error" in t.user_attrs)
        for t in study.get_trials(deepcopy=False)
    )


def _retry_interrupted(study, optuna) -> int:
    """Mark the trials a killed run left running as failed, and queue their parameters again.

    Only one ``savmarl tune`` works in a folder at a time (its lock), so a trial still
    "running" in the study belongs to a process that is gone.
    """
    states = optuna.trial.TrialState
    stale = [t for t in study.get_trials(deepcopy=False) if t.state == states.RUNNING]
    for trial in stale:
        study.tell(trial.number, state=states.FAIL)
        if trial.params:
            study.enqueue_trial(trial.params)
    return len(stale)


def run_trials(args: TuneArgs, out: str, count: int) -> int:
    """Run ``count`` trials of the study in ``out`` (in this process); the number run."""
    import torch

    torch.set_num_threads(1)
    optuna = _optuna()
    from savmarl.policies.learning import TrainingError

    study = _open_study(optuna, args, Path(out))
    study.optimize(make_objective(args, Path(out)), n_trials=count, catch=(TrainingError,))
    return count


def tune(args: TuneArgs) -> Path:
    """Run (or resume) the study into ``args.out``; the path of ``best.toml``."""
    optuna = _optuna()
    out = make_folder(Path(args.out))
    with locked_folder(out, wait=False, what="tune"), study_errors(out):
        remove_stale_temporaries(out)
        study = _open_study(optuna, args, out)
        _retry_interrupted(study, optuna)
        remaining = args.trials - _finished(study, optuna)
        if remaining > 0:
            if args.backend == "ray":
                _run_ray(args, out, remaining)
            else:
                run_trials(args, str(out), remaining)
        study = _open_study(optuna, args, out)
        return write_outputs(study, args, out)


def _run_ray(args: TuneArgs, out: Path, remaining: int) -> None:
    """Share the remaining trials among ``workers`` Ray tasks, all on the one SQLite study
    (the workers must see ``out``: a local Ray, or a cluster on a shared filesystem)."""
    from savmarl.experiments.backends import ray_session

    with ray_session(args.workers, args.address) as ray:
        workers = args.workers
        shares = [remaining // workers + (i < remaining % workers) for i in range(workers)]
        task = ray.remote(num_cpus=1, max_retries=0)(run_trials)
        ray.get([task.remote(args, str(out), share) for share in shares if share > 0])


# ---------------------------------------------------------------- outputs
def toml_value(value: Any) -> str:
    """A TOML literal of a plain value: bool, int, float, string or a list of them."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if not math.isfinite(value):
            raise ValueError(f"TOML has no literal for {value}")
        return repr(value)
    if isinstance(value, str):
        escaped = value.replace("\\", "\\\\").replace('"', '\\"')
        return f'"{escaped}"'
    if isinstance(value, list | tuple):
        return "[" + ", ".join(toml_value(v) for v in value) + "]"
    raise ValueError(f"no TOML literal for a {type(value).__name__}")


def best_toml(study, args: TuneArgs) -> str:
    """The best trial's configuration: ``[learner]`` keys of `LearnerConfig` (those the study
    fixed and those it tuned; the training weeks and seed are left to the run) and ``[env]``
    keys where the env options differ from their defaults."""
    best = study.best_trial
    config = args.config(as_config_values(best.params))
    values = config.as_dict()
    fixed = ["algorithm", "sharing", *(["network"] if args.network != "mlp" else [])]
    keys = [*fixed, *sorted(set(args.extra) - set(fixed)), *sorted(best.params)]
    lines = [
        f"# savmarl tune {args.algorithm}: the best of {len(study.trials)} trials (trial "
        f"{best.number}),",
        f"# ${best.value:,.2f} a week on {args.eval_weeks} evaluation weeks after "
        f"{args.weeks} training weeks on {Path(args.scenario).name}",
        "[learner]",
        *(f"{key} = {toml_value(values[key])}" for key in dict.fromkeys(keys)),
    ]
    changed = args.env.changed()
    if changed:
        lines += ["", "[env]", *(f"{k} = {toml_value(v)}" for k, v in sorted(changed.items()))]
    return "\n".join(lines) + "\n"


def write_outputs(study, args: TuneArgs, out: Path) -> Path:
    """``best.toml``, ``trials.csv`` and ``trials.png`` from the study."""
    optuna = _optuna()
    trials = study.get_trials(deepcopy=False)
    names = sorted({name for t in trials for name in t.params})
    rows = [
        [t.number, t.state.name.lower(), "" if t.value is None else t.value,
         max(t.intermediate_values, default="")]
        + [t.params.get(name, "") for name in names]
        for t in trials
    ]  # fmt: skip
    write_csv_atomic(out / "trials.csv", ["trial", "state", "cost", "last_week", *names], rows)
    plot_trials(trials, optuna, out / "trials.png")
    done = [t for t in trials if t.state == optuna.trial.TrialState.COMPLETE]
    if not done:
        raise SavmarlError(f"tune: no trial completed in {out} (see trials.csv)")
    return write_text_atomic(out / BEST_FILE, best_toml(study, args))


def plot_trials(trials: list, optuna, path: Path) -> Path:
    """Each trial's final cost and best so far; each trial's evaluations by week."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    states = optuna.trial.TrialState
    figure, (left, right) = plt.subplots(1, 2, figsize=(11, 4))
    best, best_line = math.inf, []
    for trial in trials:
        if trial.state == states.COMPLETE:
            left.scatter(trial.number, trial.value, color="tab:blue", zorder=3)
            best = min(best, trial.value)
        elif trial.state == states.PRUNED and trial.intermediate_values:
            last = trial.intermediate_values[max(trial.intermediate_values)]
            left.scatter(trial.number, last, color="tab:gray", marker="x", zorder=3)
        best_line.append(best)
        if trial.intermediate_values:
            steps = sorted(trial.intermediate_values)
            style = "-" if trial.state == states.COMPLETE else ":"
            right.plot(steps, [trial.intermediate_values[s] for s in steps], style, alpha=0.7)
    finite = [(i, b) for i, b in enumerate(best_line) if math.isfinite(b)]
    if finite:
        left.step(*zip(*finite, strict=True), where="post", color="tab:red", label="best so far")
        left.legend()
    left.set(xlabel="trial", ylabel="evaluation cost ($ a week)", title="trials (x: pruned)")
    right.set(xlabel="training week", ylabel="evaluation cost ($ a week)",
              title="evaluations of each trial (dotted: pruned)")  # fmt: skip
    figure.tight_layout()
    with atomic_output(path) as temporary:
        figure.savefig(temporary, format="png", dpi=100)
    plt.close(figure)
    return path


def read_trials_csv(path: str | os.PathLike) -> list[dict[str, str]]:
    """The rows of a ``trials.csv``, read as bounded lines (`savmarl.io.bounded_lines`)."""
    try:
        return list(csv.DictReader(bounded_lines(path, "trials")))
    except csv.Error as error:  # its messages never quote the file
        raise SavmarlError(f"trials {path}: not a CSV savmarl reads ({error})") from None
