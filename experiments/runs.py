"""One run of an experiment: what it is (`RunSpec`), where it lives, and how it is executed.

A run is either a training run of a learner or a week-by-week evaluation of a fixed policy
(a baseline). Both write the same files into ``RUN_DIR/<run id>/``:

- ``spec.json``: the run's fields, written first;
- ``weeks.csv``: one row per week (the columns of `policies.records.WeekRecord`), rewritten
  atomically after every week;
- ``evaluation.csv``: one row per evaluation week (the columns of
  `policies.records.EvalRecord`): a training run's greedy policy every ``eval_every`` weeks
  and after the last, a baseline's policy once after its weeks; written at the end;
- ``validation.csv``: a training run with ``learner.validation_weeks``: the same rows on the
  validation weeks, which choose the evaluation the run reports;
- ``checkpoint.pt``: a training run's state after its last completed week;
- ``done.json``: written atomically last, with ``reported_after_week``, the evaluation the
  run reports (its last, unless validation weeks chose another). A run is complete when it
  exists.

Week ``w`` of any run with seed ``s`` simulates the env seeded with ``week_seed(s, w)``, so a
baseline sees exactly the clients a learner sees in its training week ``w``, and runs compare
pairwise week by week. Evaluation week ``i`` of every run simulates the env seeded with
``evaluation_seed(i)``, which no training week ever uses: the tables compare every method on
the same unseen weeks.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import json
import os
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from savmarl.envs.core import EnvConfig
from savmarl.envs.parallel import FleetPlannerParallelEnv
from savmarl.envs.planner import action_table
from savmarl.envs.rollout import play_episode, policy_env_config
from savmarl.errors import ConfigError, SavmarlError
from savmarl.io import (
    check_regular_file,
    locked_folder,
    make_folder,
    read_json,
    remove_stale_temporaries,
    write_json_atomic,
)
from savmarl.policies import POLICIES, PolicyContext, make_policy
from savmarl.policies.algorithms import ALGORITHM_NAMES
from savmarl.scenario import get_builtin, list_scenarios, load_scenario
from savmarl.scenario.folder import FORMAT_FILES
from savmarl.sim import summarize
from savmarl.validation import check_choice, check_integer
from savmarl.vocabulary import SHARING

KINDS = ("train", "baseline")
SPEC_OWNED = ("algorithm", "sharing", "weeks", "seed")
"""`LearnerConfig` fields a `RunSpec` sets itself (method, sharing, weeks, seed)."""
DONE = "done.json"
WEEKS = "weeks.csv"
EVALUATION = "evaluation.csv"
VALIDATION = "validation.csv"
SPEC = "spec.json"
CHECKPOINT = "checkpoint.pt"
TENSORBOARD = "tb"
"""A training run's TensorBoard event files (a folder), beside its CSVs."""


@dataclass(frozen=True)
class RunSpec:
    """Everything that defines one run. Its `run_id` is derived from these fields alone."""

    kind: str
    """``"train"`` (a learner trained week by week) or ``"baseline"`` (a fixed policy)."""
    method: str
    """The algorithm of a training run (a name in `policies.algorithms.ALGORITHMS`) or the
    policy of a baseline run (a name registered in `policies.POLICIES`)."""
    sharing: str = "centralised"
    """How a learner shares its network: centralised, shared or independent. Baselines always
    decide as the centralised planner."""
    env: EnvConfig = field(default_factory=EnvConfig)
    """The env options. A run plays whole weeks with the mask in the info, so it leaves
    ``episode_hours``, ``mask_mode`` and ``render_mode`` at their defaults."""
    seed: int = 0
    weeks: int = 100
    """Training weeks of a learner; weeks a baseline is simulated on before its evaluation
    weeks (0: the evaluation weeks only)."""
    scenario: str = "atlanta21"
    """A built-in scenario name or the path of a scenario folder."""
    fleet_size: int | None = None
    """Override of the scenario's fleet (`Scenario.with_fleet`); None keeps it."""
    checkpoint: str | None = None
    """Trained weights for a baseline run of a learned policy (dqn, ddqn, reinforce)."""
    checkpoint_sha256: str | None = None
    """The checkpoint file's digest: the run id follows the weights, not the path."""
    scenario_sha256: str | None = None
    """The scenario's content digest (`Scenario.content_digest`), computed when left None:
    the run id follows what the scenario holds, not its name or path, so an edited folder or
    a recalibrated built-in gives a new run."""
    learner: tuple[tuple[str, Any], ...] = ()
    """A training run's `LearnerConfig` settings besides the fields above (``--set
    learner.gamma=0.5`` and the like), as sorted (field, value) pairs; () for a baseline."""
    baseline_eval_weeks: int | None = None
    """A baseline run's evaluation weeks (None: `LearnerConfig`'s default); a training run
    takes ``eval_weeks`` from its learner settings."""

    def __post_init__(self) -> None:
        check_choice("kind", self.kind, KINDS)
        if self.kind == "train" and self.method not in ALGORITHM_NAMES:
            raise ConfigError("method", self.method, f"a learner, one of {ALGORITHM_NAMES}")
        if self.kind == "baseline" and self.method not in POLICIES:
            raise ConfigError("method", self.method, f"a policy, one of {tuple(POLICIES)}")
        check_choice("sharing", self.sharing, SHARING)
        if self.kind == "baseline" and self.sharing != "centralised":
            raise ConfigError("sharing", self.sharing, "'centralised' for a baseline run")
        if not isinstance(self.env, EnvConfig):
            raise ConfigError("env", self.env, "an EnvConfig")
        for name in ("episode_hours", "mask_mode", "render_mode"):
            if name in self.env.changed():
                value = getattr(self.env, name)
                raise ConfigError(f"env.{name}", value, "its default: a run sets it itself")
        if self.kind == "baseline" and not POLICIES[self.method].trained:
            # a fixed policy reads the study's observation whatever the env says: one id
            object.__setattr__(self, "env", self.env.replace(observation="study"))
        if self.env.actions == "all":  # k means nothing here; keep the id unique
            object.__setattr__(self, "env", self.env.replace(k=EnvConfig().k))
        check_integer("seed", self.seed, 0)
        # a baseline run of 0 weeks plays the evaluation weeks only (a costly planner's)
        check_integer("weeks", self.weeks, 0 if self.kind == "baseline" else 1)
        if self.fleet_size is not None:
            check_integer("fleet_size", self.fleet_size, 1)
        if not isinstance(self.scenario, str) or not self.scenario:
            raise ConfigError("scenario", self.scenario, "a built-in name or a path")
        if self.scenario_sha256 is None:
            object.__setattr__(self, "scenario_sha256", scenario_digest(self.scenario))
        pairs = dict(self.learner)
        owned = sorted(set(pairs) & set(SPEC_OWNED))
        if owned:
            raise ConfigError(
                f"learner.{owned[0]}", pairs[owned[0]], "left out: the run's own field sets it"
            )
        if pairs and self.kind != "train":
            raise ConfigError("learner", pairs, "no learner settings for a baseline run")
        if self.baseline_eval_weeks is not None:
            if self.kind == "train":
                raise ConfigError(
                    "baseline_eval_weeks", self.baseline_eval_weeks,
                    "None for a training run (set learner eval_weeks)",
                )  # fmt: skip
            check_integer("baseline_eval_weeks", self.baseline_eval_weeks, 0)
        object.__setattr__(self, "learner", tuple(sorted(pairs.items())))
        if self.kind == "train":
            self.learner_config()  # every setting checked now, not when the run starts

    def learner_config(self) -> Any:  # a LearnerConfig, imported late: torch-free listing
        """A training run's resolved `LearnerConfig`: its fields with its settings over the
        defaults."""
        from savmarl.policies.config import LearnerConfig

        return LearnerConfig(
            algorithm=self.method, sharing=self.sharing, weeks=self.weeks, seed=self.seed,
            **dict(self.learner),
        )  # fmt: skip

    @property
    def eval_weeks(self) -> int:
        """How many of the fixed evaluation weeks the run is evaluated on."""
        if self.kind == "train":
            return self.learner_config().eval_weeks
        if self.baseline_eval_weeks is not None:
            return self.baseline_eval_weeks
        from savmarl.policies.config import LearnerConfig

        return LearnerConfig().eval_weeks

    def resolved(self) -> dict[str, Any]:
        """The whole configuration the run executes: every env option and, for a training run,
        every learner field, defaults included. The run id follows it, so a changed default
        or setting never reuses an old result."""
        resolved: dict[str, Any] = {"env": self.env.as_dict(), "eval_weeks": self.eval_weeks}
        if self.kind == "train":
            resolved["learner"] = self.learner_config().as_dict()
        return resolved

    @property
    def run_id(self) -> str:
        """A readable, stable folder name: the main fields, then a digest of all of them and
        of the resolved configuration (`resolved`)."""
        fields = self.as_dict()
        fields.pop("checkpoint")  # the digest stands for the weights wherever they are
        fields["resolved"] = self.resolved()
        digest = hashlib.sha256(json.dumps(fields, sort_keys=True).encode()).hexdigest()[:10]
        parts = [self.method]
        if self.kind == "train":
            parts.append(self.sharing)
        parts.append(f"{self.actions}{self.k}" if self.actions == "nearest" else "all")
        if self.fleet_size is not None:
            parts.append(f"fleet{self.fleet_size}")
        parts.append(f"seed{self.seed}")
        return "-".join([*parts, digest])

    @property
    def actions(self) -> str:
        """The action space: ``"nearest"`` or ``"all"``."""
        return self.env.actions

    @property
    def k(self) -> int:
        """Zones per nearest action; 0 for ``actions="all"``, which ignores it."""
        return self.env.k if self.env.actions == "nearest" else 0

    def as_dict(self) -> dict[str, Any]:
        """A JSON-ready copy of the fields, the env's options flattened among them.

        ``actions`` and ``k`` are always there; the env's other options only where they differ
        from their defaults, so adding an env option (with a default) changes no run id.
        """
        extra = {n: v for n, v in self.env.changed().items() if n not in ("actions", "k")}
        fields = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        fields.pop("env")
        if fields["baseline_eval_weeks"] is None:
            fields.pop("baseline_eval_weeks")
        head = {name: fields.pop(name) for name in ("kind", "method", "sharing")}
        learner = fields.pop("learner")
        if learner:  # listed where set, as "learner.gamma"
            fields.update({f"learner.{k}": list(v) if isinstance(v, tuple) else v
                           for k, v in learner})  # fmt: skip
        return {**head, "actions": self.actions, "k": self.k, **extra, **fields}


@dataclass(frozen=True)
class Arm:
    """One run as an experiment sees it: the label it is reported under, and its spec.

    The runs of one label differ only by seed; the report pools them.
    """

    label: str
    spec: RunSpec


def scenario_digest(path: str) -> str:
    """The content digest of a built-in scenario, or of the scenario folder at ``path``
    (cached while its files are unchanged: an experiment makes many specs of one scenario)."""
    if path in list_scenarios():
        return get_builtin(path).content_digest()  # built once and cached
    folder = Path(path)
    folder = folder.parent if folder.suffix == ".toml" else folder
    signature = []
    for name in sorted(FORMAT_FILES):
        try:
            stat = (folder / name).stat()
        except OSError:
            continue
        signature.append((name, stat.st_mtime_ns, stat.st_size, stat.st_ino))
    return _cached_digest(str(Path(path).resolve()), tuple(signature))


@functools.lru_cache(maxsize=64)
def _cached_digest(path: str, signature: tuple) -> str:
    return load_scenario(path).content_digest()


def file_sha256(path: str | os.PathLike) -> str:
    """The hex digest of a plain file's bytes (a FIFO, which would block, is refused)."""
    check_regular_file(path, "file")
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        for block in iter(lambda: handle.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def policy_seed(run_seed: int, week: int) -> int:
    """The seed of a baseline policy's own generator in week ``week`` of a run."""
    # a stream apart from week_seed's: the trailing 1 keeps the two sequences distinct
    return int(np.random.SeedSequence([run_seed, week, 1]).generate_state(1)[0])


def evaluation_policy_seed(run_seed: int, index: int) -> int:
    """The seed of a baseline policy's own generator in evaluation week ``index``."""
    # apart from policy_seed's stream: the trailing 2
    return int(np.random.SeedSequence([run_seed, index, 2]).generate_state(1)[0])


def is_done(spec: RunSpec, run_dir: str | os.PathLike) -> bool:
    """Whether the run has completed (its ``done.json`` exists)."""
    return (Path(run_dir) / spec.run_id / DONE).exists()


def execute(
    spec: RunSpec,
    run_dir: str | os.PathLike,
    on_week: Callable[[Any], None] | None = None,
    *,
    tensorboard: bool = True,
) -> Path:
    """Run ``spec`` into ``run_dir/<run id>/`` and return that folder.

    A complete run is left as it is. A half-finished training run resumes from its checkpoint
    and a half-finished baseline run from the weeks in its ``weeks.csv``; either way the files
    end exactly as an uninterrupted run leaves them. ``on_week(record)`` is called after each
    newly simulated week (for progress bars). ``tensorboard``: a training run writes
    TensorBoard event files in the folder's ``tb/`` (`savmarl.policies.eventlog`); they are
    no part of the run's id or results.
    """
    folder = Path(run_dir) / spec.run_id
    if (folder / DONE).exists():
        return folder
    make_folder(folder)
    # one process at a time runs a run: a rerun started while another process (or a killed
    # experiment's last worker) is in it waits here; the lock dies with its holder
    with locked_folder(folder):
        if (folder / DONE).exists():  # another process finished it while we waited
            return folder
        remove_stale_temporaries(folder)  # what a killed writer of this run left
        _execute(spec, folder, on_week, tensorboard)
    return folder


def _execute(
    spec: RunSpec,
    folder: Path,
    on_week: Callable[[Any], None] | None,
    tensorboard: bool = True,
) -> None:
    from savmarl.policies.records import has_fares, write_evaluations_csv, write_weeks_csv

    scenario = load_scenario(spec.scenario)
    if spec.scenario_sha256 is not None and scenario.content_digest() != spec.scenario_sha256:
        raise SavmarlError(
            f"scenario {spec.scenario}: its content changed after run {spec.run_id} was planned "
            "(its digest differs); run the experiment again to plan runs on what it holds now"
        )
    write_json_atomic(
        folder / SPEC, {"run_id": spec.run_id, **spec.as_dict(), "resolved": spec.resolved()}
    )
    if spec.fleet_size is not None:
        scenario = scenario.with_fleet(spec.fleet_size)
    validations: list = []
    if spec.kind == "train":
        result = _train(spec, scenario, folder, on_week, tensorboard)
        records, evaluations, validations = result.weeks, result.evaluations, result.validations
        reported_week = result.reported_week
    else:
        records, evaluations = _evaluate(spec, scenario, folder, on_week)
        reported_week = spec.weeks
    fares = has_fares(scenario)
    write_weeks_csv(folder / WEEKS, records, fares=fares)
    write_evaluations_csv(folder / EVALUATION, evaluations, fares=fares)
    if validations:
        write_evaluations_csv(folder / VALIDATION, validations, fares=fares)
    done = {
        "run_id": spec.run_id,
        "weeks": len(records),
        "reported_after_week": reported_week,
        "scenario_name": scenario.name,
        "fleet_size": scenario.fleet_size,
        "spec": spec.as_dict(),
    }
    if fares:  # the experiment's files then carry revenue and profit (`collect`)
        done["fares"] = True
    write_json_atomic(folder / DONE, done)


def _train(
    spec: RunSpec, scenario, folder: Path, on_week, tensorboard: bool = True
) -> Any:  # a TrainResult
    from savmarl.policies.checkpoint import load_checkpoint
    from savmarl.policies.eventlog import TrainingLog
    from savmarl.policies.records import WeekRecord, has_fares, write_weeks_csv
    from savmarl.policies.training import train

    config = spec.learner_config()
    records: list = []

    def after_week(record) -> None:
        if len(records) != record.week:
            # resumed: the weeks before this one are in the checkpoint, which holds this one too
            saved = load_checkpoint(folder / CHECKPOINT)["weeks"]
            records[:] = [WeekRecord(**r) for r in saved[: record.week]]
        records.append(record)
        # the checkpoint is what resumes; weeks.csv is for people watching the run
        write_weeks_csv(folder / WEEKS, records, fares=has_fares(scenario))
        if on_week is not None:
            on_week(record)

    log = None
    if tensorboard:
        hparams = {"run_id": spec.run_id, "learner": config.as_dict(), "env": spec.env.as_dict()}
        log = TrainingLog(folder / TENSORBOARD, hparams)
    try:
        result = train(
            scenario, config, env=spec.env, checkpoint=folder / CHECKPOINT, on_week=after_week,
            log=log,
        )  # fmt: skip
    except BaseException:
        if log is not None:
            log.close()
        raise
    if log is not None:
        reported = result.reported_evaluation()
        log.close(sum(r.total_cost for r in reported) / len(reported) if reported else None)
    return result


def _evaluate(spec: RunSpec, scenario, folder: Path, on_week) -> tuple[list, list]:
    """Simulate the policy for each week on the training weeks' env seeds, then on the
    evaluation weeks every learner is evaluated on."""
    from savmarl.policies.records import (
        EvalRecord,
        WeekRecord,
        has_fares,
        read_weeks_csv,
        write_weeks_csv,
    )
    from savmarl.policies.seeds import evaluation_seed, week_seed

    records = read_weeks_csv(folder / WEEKS) if (folder / WEEKS).exists() else []
    records = records[: spec.weeks]
    table = action_table(scenario, spec.env.actions, spec.env.k)
    step = spec.env.step_minutes
    fares = has_fares(scenario)
    context = PolicyContext(scenario, table, spec.checkpoint, step_minutes=step)
    # an instance, not the class: a learned policy's observation is its checkpoint's
    # the spec's own episode: a week (its episode_hours stay the default), or its episode_steps
    config = policy_env_config(make_policy(spec.method, context), spec.env, None)
    env = FleetPlannerParallelEnv(scenario, config)
    for week in range(len(records), spec.weeks):
        # a fresh policy every week: each week depends on its seeds only, so resuming is exact
        policy = make_policy(spec.method, context)
        episode = play_episode(
            env, policy, week_seed(spec.seed, week), policy_seed(spec.seed, week)
        )
        summary = summarize(episode.hours, scenario.fleet_size, step)
        record = WeekRecord.from_summary(week, episode.reward, summary, fares=fares)
        records.append(record)
        write_weeks_csv(folder / WEEKS, records, fares=fares)
        if on_week is not None:
            on_week(record)
    evaluations = []
    for index in range(spec.eval_weeks):  # a few weeks: recomputed rather than resumed
        policy = make_policy(spec.method, context)
        episode = play_episode(
            env, policy, evaluation_seed(index), evaluation_policy_seed(spec.seed, index)
        )
        summary = summarize(episode.hours, scenario.fleet_size, step)
        evaluations.append(
            EvalRecord.from_summary(spec.weeks, index, episode.reward, summary, fares=fares)
        )
    return records, evaluations


def read_done(spec: RunSpec, run_dir: str | os.PathLike) -> dict[str, Any]:
    """The ``done.json`` of a complete run."""
    path = Path(run_dir) / spec.run_id / DONE
    try:
        return read_json(path, "run record")
    except FileNotFoundError:
        raise SavmarlError(f"run {spec.run_id}: not complete (no {path})") from None
