"""What every experiment shares: its typed options, its output folder, and running its arms."""

from __future__ import annotations

import functools
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from savmarl.errors import ConfigError
from savmarl.io import make_folder, remove_stale_temporaries
from savmarl.policies import fixed_policies
from savmarl.policies.algorithms import ALGORITHMS
from savmarl.scenario import list_scenarios
from savmarl.validation import check_choice, check_integer
from savmarl.vocabulary import BACKENDS, MATCHINGS, PATIENCES, PROTOCOL_NAMES

if TYPE_CHECKING:  # the runs and settings load the envs (numba): imported where they are used
    from savmarl.envs.core import EnvConfig
    from savmarl.experiments.runs import Arm
    from savmarl.policies.settings import Settings

TAIL_WEEKS = 10
"""The honest tables also average each run's last 10 weeks: one week is one demand draw."""
BEST_SEEDS = 2
"""The study's protocol: the best of two seeds, week by week."""
NAMES = {**{name: entry.label for name, entry in ALGORITHMS.items()}, "lp": "LP"}
"""Display names: every learner's label (`savmarl.policies.algorithms`), and the LP's; a
policy not listed is shown by its registered name."""
ACTION_NAMES = {"all": "all zones", "nearest": "{k} nearest"}
STEP_FIELDS = ("step_minutes", "episode_steps", "matching", "patience")
"""The env options an experiment takes as its own options, by their `EnvConfig` names."""
QUICK_BUDGET = {"weeks": 2, "seeds": 2}
"""``--quick``: the smallest budgets that still give every table (best of 2 needs 2 seeds)."""
EXPERIMENT_OWNED = {
    "algorithm": "left out: the experiment's arms name their algorithms",
    "sharing": "left out: the experiment's arms name their sharing",
    "weeks": "left out: use --weeks",
    "seed": "left out: use --seeds",
    "actions": "left out: the experiment's arms (or --actions) name the action space",
    "k": "left out: use --k",
}
"""Settings an experiment sets itself, and what to do instead."""
RESUME = (
    " Running the same command again resumes: completed runs are kept and a half-finished run "
    "continues from its last week."
)


@dataclass(frozen=True)
class ExperimentArgs:
    """Options every experiment takes (see ``savmarl experiment NAME --help``)."""

    out: str = field(metadata={"metavar": "DIR"})
    """The run directory: results.csv, summary.json, report.md, PNG figures and runs/."""
    scenario: str = field(default="atlanta21", metadata={"metavar": "NAME_OR_PATH"})
    """A built-in scenario or the path of a scenario folder."""
    seeds: int = 5
    """Seeds per arm: 0, 1, ..., seeds - 1."""
    weeks: int = 100
    """Weeks per run (training weeks for learners)."""
    workers: int = 1
    """Runs at a time (1: in this process; more: local processes or CPUs of a local Ray)."""
    backend: str = field(default="local", metadata={"choices": BACKENDS})
    """Local processes, or a Ray cluster (savmarl[ray])."""
    address: str | None = field(default=None, metadata={"metavar": "ADDR"})
    """With the ray backend: the cluster's address (none: start a local Ray)."""
    progress: bool = True
    """Progress bars on stderr."""
    tensorboard: bool = True
    """Event files for TensorBoard of each learner's run, in its folder's tb/ (no part of a
    run's id or results)."""
    runs: str | None = field(default=None, metadata={"metavar": "DIR"})
    """Where the runs live (default OUT/runs); experiments sharing one reuse its runs."""
    config: str | None = field(default=None, metadata={"metavar": "FILE.toml"})
    """Learner and env settings of the training runs: a TOML file of [learner] and [env]
    tables, or a shipped one by name, e.g. study (docs/learners.md)."""
    set: tuple[str, ...] = field(default=(), metadata={"metavar": "KEY=VALUE", "append": True})
    """One setting over the file's, e.g. learner.gamma=0.5 or env.observation=study
    (repeatable)."""
    tuned: bool = False
    """Each learner starts from the tuned settings shipped for its algorithm on this scenario
    (SCENARIO-ALGORITHM, docs/learners.md), under --config and --set."""
    step_minutes: int | None = field(default=None, metadata={"metavar": "MIN"})
    """Minutes per decision step of every run, a divisor of 60 (none: 60, the study's hours)."""
    episode_steps: int | None = None
    """Decision steps per episode; a run's "week" is then one episode of this many steps."""
    matching: str | None = field(default=None, metadata={"choices": MATCHINGS})
    """Who serves a client: the nearest vehicle within the pick-up radius (radius), or only
    a vehicle of the client's zone (zone)."""
    patience: str | None = field(default=None, metadata={"choices": PATIENCES})
    """How long a client waits: up to the scenario's limit (scenario), or one step (step)."""
    protocol: str | None = field(default=None, metadata={"choices": PROTOCOL_NAMES})
    """A benchmark's protocol preset for every run (rl4amod: the city's start hour and step,
    20-step episodes, zone matching, one-step patience, the profit reward); an env option
    given against it (by the options above, --config or --set) is an error."""

    def __post_init__(self) -> None:
        from savmarl.experiments.runs import SPEC_OWNED

        for name in ("seeds", "weeks", "workers"):
            check_integer(name, getattr(self, name), 1)
        check_choice("backend", self.backend, BACKENDS)
        if self.address is not None and self.backend != "ray":
            raise ConfigError("address", self.address, "no address unless --backend ray")
        if isinstance(self.scenario, str) and self.scenario:
            # a path made absolute, so that every worker finds it
            object.__setattr__(self, "scenario", scenario_key(self.scenario))
        object.__setattr__(self, "set", tuple(self.set))
        settings = self.settings  # read and checked now: a bad key stops before any run
        if self.tuned:
            for algorithm in getattr(self, "algorithms", ()):
                tuned_settings(self.scenario, algorithm)  # shipped, or stop before any run
        for name in SPEC_OWNED:
            if name in settings.learner_values():
                value = settings.learner_values()[name]
                raise ConfigError(f"learner.{name}", value, EXPERIMENT_OWNED[name])
        for name in ("actions", "k"):
            if name in settings.env_values():
                value = settings.env_values()[name]
                raise ConfigError(f"env.{name}", value, EXPERIMENT_OWNED[name])
        if self.protocol is not None or self.step_options():
            self.learning_env()  # the env's own checks, before any run

    def step_options(self) -> dict[str, Any]:
        """The env options of `STEP_FIELDS` given (none: every run's env is the study's)."""
        values = {name: getattr(self, name) for name in STEP_FIELDS}
        return {name: value for name, value in values.items() if value is not None}

    def env_budget(self) -> dict[str, Any]:
        """The runs' env options that are not the study's hourly week (their step, episode,
        matching, patience and reward), for a report's budget; none at the defaults."""
        if self.protocol is None and not self.step_options():
            return {}
        env = self.baseline_env()
        shown = (*STEP_FIELDS, "reward", "start_hour")
        changed = {name: value for name, value in env.changed().items() if name in shown}
        return {**({"protocol": self.protocol} if self.protocol else {}), **changed}

    def env_note(self) -> str:
        """`env_budget` as the report's line (empty at the defaults)."""
        budget = self.env_budget()
        if not budget:
            return ""
        env = self.baseline_env()
        parts = [f"decision steps of {env.step_minutes} minutes"]
        if env.episode_steps is not None:
            parts.append(f'a "week" is one episode of {env.episode_steps} steps')
        parts += [f"{name} {budget[name]}" for name in ("matching", "patience") if name in budget]
        parts.append(f"reward {env.reward}")
        head = f"Protocol {self.protocol}: " if self.protocol else "Env: "
        return head + "; ".join(parts) + "."

    @functools.cached_property
    def settings(self) -> Settings:
        """The ``--config`` file's settings with each ``--set`` over them."""
        from savmarl.policies.settings import read_settings

        return read_settings(self.config, self.set)

    def settings_for(self, algorithm: str | None) -> Settings:
        """The settings of ``algorithm``'s training runs: under ``tuned``, its shipped tuned
        settings with the experiment's over them."""
        if not self.tuned or algorithm is None:
            return self.settings
        return tuned_settings(self.scenario, algorithm).merged(self.settings)

    def learning_env(self, algorithm: str | None = None, **options: Any) -> EnvConfig:
        """The env of ``algorithm``'s training runs: `LEARNING_ENV`, the settings, then the
        experiment's own ``options`` (its action space)."""
        from savmarl.policies.settings import LEARNING_ENV, protocol_env

        explicit = {**self.settings_for(algorithm).env_values(), **self.step_options(), **options}
        scenario = None
        if self.protocol is not None:
            from savmarl.scenario import load_scenario

            scenario = load_scenario(self.scenario)
        return protocol_env(self.protocol, scenario, LEARNING_ENV, explicit)

    def baseline_env(self, **options: Any) -> EnvConfig:
        """The env of the baseline runs: the training runs' (the baselines read the study's
        observation whatever it says; `savmarl.envs.rollout.policy_env_config`)."""
        return self.learning_env(**options)

    def eval_weeks(self) -> int:
        """The evaluation weeks of every run: the learner setting, else its default."""
        return self.settings.learner_config(algorithm="dqn").eval_weeks

    def learner_settings(self, algorithm: str) -> tuple[tuple[str, Any], ...]:
        """The learner settings of ``algorithm``'s training runs (`RunSpec.learner`): the
        commands' learning defaults (`LEARNING_LEARNER`: checkpoints chosen on validation
        weeks), then `settings_for`. A setting of a later field at its old default is left
        out, so ``--set learner.validation_weeks=0`` gives the runs made before, ids and all."""
        from savmarl.policies.settings import LEARNING_LEARNER, without_added_defaults

        return without_added_defaults(LEARNING_LEARNER.merged(self.settings_for(algorithm))).learner

    @property
    def run_dir(self) -> Path:
        """The folder that holds the runs."""
        return Path(self.runs) if self.runs else Path(self.out) / "runs"


def tuned_settings(scenario: str, algorithm: str) -> Settings:
    """The learner settings shipped as tuned for ``algorithm`` on the built-in ``scenario``."""
    from savmarl.policies.settings import BEST_PREFIX, read_settings, shipped_configs

    name = f"{scenario}-{algorithm}"
    shipped = shipped_configs()
    if name not in shipped:
        tuned = [n for n in shipped if n != "study" and not n.startswith(BEST_PREFIX)]
        raise ConfigError(
            "tuned", f"{algorithm} on {scenario}",
            f"a learner and scenario with shipped tuned settings ({', '.join(tuned)})",
        )  # fmt: skip
    return read_settings(name)


def scenario_key(name_or_path: str) -> str:
    """A built-in name as it is, a path made absolute (every worker must find it)."""
    if name_or_path in list_scenarios():
        return name_or_path
    return str(Path(name_or_path).resolve())


def prepare(args: ExperimentArgs) -> Path:
    """Create the output folder and clear the temporary files a killed savmarl process left.

    Only files named as `savmarl.io` names its temporary files, and only those whose writer is
    no longer running, are removed: a user's own ``.*.tmp`` file stays, and so does the file
    another experiment is writing its report through at this moment. A run's own folder is
    cleared the same way when the run starts, under its lock.
    """
    out = Path(args.out)
    make_folder(out)
    remove_stale_temporaries(out)
    return out


def run_arms(args: ExperimentArgs, arms: Sequence[Arm], experiment: str) -> Path:
    """Run every arm's spec on the chosen backend and collect them into ``results.csv`` (the
    training weeks) and ``evaluation.csv`` (the evaluation weeks) beside it."""
    from savmarl.experiments.backends import run_specs
    from savmarl.experiments.results import collect, collect_evaluations

    run_specs(
        [arm.spec for arm in arms],
        args.run_dir,
        workers=args.workers,
        backend=args.backend,
        address=args.address,
        progress=args.progress,
        tensorboard=args.tensorboard,
    )
    collect_evaluations(arms, args.run_dir, Path(args.out) / "evaluation.csv", experiment)
    return collect(arms, args.run_dir, Path(args.out) / "results.csv", experiment)


SIDE_BASELINES = ("stay",)
"""The fixed policies exp1 and decentral run beside their learners: the headline judges every
learner against the best baseline, and never relocating is a strong one."""


def check_baselines(name: str, policies: Sequence[str]) -> None:
    """Every name a fixed policy."""
    fixed = fixed_policies()
    for policy in policies:
        if policy not in fixed:
            raise ConfigError(name, policy, f"a fixed policy, one of {fixed}")


def baseline_arm(
    args: ExperimentArgs, policy: str, seed: int, weeks: int | None = None, **env: Any
) -> Arm:
    """The run of a fixed policy beside the learners: on the training runs' weeks (``weeks``
    of them, default ``args.weeks``; 0: the evaluation weeks only) and evaluation weeks, in the
    env of ``env`` options (the action space)."""
    from savmarl.experiments.runs import Arm, RunSpec

    spec = RunSpec(
        "baseline", policy, env=args.baseline_env(**env), seed=seed,
        weeks=args.weeks if weeks is None else weeks, scenario=args.scenario,
        baseline_eval_weeks=args.eval_weeks(),
    )  # fmt: skip
    return Arm(NAMES.get(policy, policy), spec)


def action_name(actions: str, k: int) -> str:
    """The label of an action space: "all zones" or "4 nearest"."""
    return ACTION_NAMES[actions].format(k=k)
