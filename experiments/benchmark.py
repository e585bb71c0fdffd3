"""The benchmark: every learner and every baseline on the study's cities and RL4AMOD's, each
read against ``stay``, the best perfect-information reference and the LP bound.

Recipe: for every scenario, under its own protocol (``atlanta21`` and ``manhattan61``: the
study's hourly weeks, the cost objective; RL4AMOD's ten cities: ``--protocol rl4amod``, 20
steps, the profit objective), train each learner of the registry (`savmarl.policies.algorithms`)
for ``--weeks`` training episodes per seed, on a decision and a network the learner's entry
says it learns, and play each baseline of the policy registry. Seed ``s`` is one replication:
the learner trained with run seed ``s`` and every policy evaluated on held-out episode ``s``,
env seed ``2**32 + s`` (`savmarl.policies.seeds.evaluation_seed`), which no training episode
of any run ever uses. Every policy meets the same clients on it, and the LP bound
(`savmarl.policies.flownet.bound_lp`) is solved on exactly those clients, so every saving and
share is paired by seed. The table gives, over seeds (mean ± 95% interval): the episode's
cost or profit, its share of ``stay``'s, its share of the best reference's (the field's "% of
the oracle") and of the bound's, and the saving over ``stay``.

    savmarl experiment benchmark --out runs/benchmark [--scenarios atlanta21,nyc_brooklyn]
        [--seeds 5] [--weeks 20] [--algorithms dqn,ppo] [--policies stay,mpc,flow_oracle]
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import json
import math
import sys
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from savmarl.errors import ConfigError
from savmarl.experiments.rl4amod import CITIES
from savmarl.io import (
    read_json,
    write_bytes_atomic,
    write_csv_atomic,
    write_json_atomic,
    write_text_atomic,
)
from savmarl.policies import POLICIES, fixed_policies
from savmarl.policies.algorithms import ALGORITHM_NAMES, ALGORITHMS
from savmarl.validation import check_choice, check_integer

if TYPE_CHECKING:  # the runs load the envs (numba): imported where they are used
    from savmarl.envs.core import EnvConfig
    from savmarl.experiments.common import ExperimentArgs
    from savmarl.experiments.runs import RunSpec
    from savmarl.policies.settings import Settings

SCENARIOS: dict[str, str | None] = {
    "atlanta21": None,
    "manhattan61": None,
    **{city: "rl4amod" for city in CITIES},
}
"""Every scenario of the benchmark and the protocol it is played under (None: the study's
hourly weeks)."""
STAY = "stay"
"""The policy every share is read against: never relocating."""
BOUND = "bound"
"""The table's name for the LP bound of each held-out episode."""
BOUND_STEP_MIN = 20
"""The bound's longest network step (minutes): the headroom's 20 on hourly weeks; a shorter
decision step (RL4AMOD's 3 to 5 minutes) is the bound's step itself."""
BOUND_SCENARIOS = tuple(name for name in SCENARIOS if name != "manhattan61")
"""The scenarios whose bound is solved by default. ``manhattan61``'s weekly LP has about 8
times the columns of ``atlanta21``'s (whose week takes about 7 minutes of CPU a seed)."""
WEEKS = 30
"""Training episodes per learner by default: a small budget that shows where each learner
stands early, not a trained learner (the study trains 100 weeks; docs/learners.md). Under
RL4AMOD's 20-step episodes it is 600 steps, past the 500 that DQN's replay fills before its
first update (``learning_starts``)."""
COST, PROFIT = "cost", "profit"
"""The two objectives: the study's weekly cost (lower is better) and RL4AMOD's profit."""
FOLDER_BOUNDS = "bounds"
"""Where each held-out episode's bound is kept, one JSON file an episode."""
FIGURE = "benchmark.png"
COLOURS = {"baseline": "tab:blue", "reference": "tab:green", "learner": "tab:orange",
           BOUND: "tab:gray"}  # fmt: skip
"""The figure's bar colour of each kind of row (stay's is grey, as the bound's)."""

QUICK = {"seeds": 2, "weeks": 2, "scenarios": ("nyc_brooklyn",), "policies": (
    "stay", "equal_distribution", "flow_oracle")}  # fmt: skip
HELP = "every learner and baseline against stay, the oracle and the bound"
DESCRIPTION = (
    "The benchmark: every registered learner (trained --weeks episodes a seed) and every "
    "baseline on atlanta21, manhattan61 (cost) and RL4AMOD's ten cities under its protocol "
    "(profit), evaluated on held-out episodes; each policy's cost or profit as a share of "
    "stay's, of the best perfect-information reference's and of the LP bound's, paired by seed."
)


@dataclass(frozen=True)
class Args:
    """benchmark's options."""

    out: str = field(metadata={"metavar": "DIR"})
    """The report's folder: results.csv, episodes.csv, report.md, benchmark.png and runs/."""
    scenarios: tuple[str, ...] = field(
        default=tuple(SCENARIOS), metadata={"choices": tuple(SCENARIOS)}
    )
    """The scenarios: atlanta21 and manhattan61 under the study's weeks, RL4AMOD's cities
    under its protocol."""
    seeds: int = 5
    """Replications: seed s trains each learner with run seed s and plays every policy on
    held-out episode s."""
    weeks: int = WEEKS
    """Training episodes per learner and seed (a week, or a protocol's 20-step episode)."""
    algorithms: tuple[str, ...] = field(
        default=ALGORITHM_NAMES, metadata={"choices": ALGORITHM_NAMES}
    )
    """The learners (every registered one by default)."""
    policies: tuple[str, ...] = field(
        default=tuple(fixed_policies()), metadata={"choices": tuple(fixed_policies())}
    )
    """The baselines, a perfect-information reference (flow_oracle) among them; stay is
    always played."""
    bound: bool = True
    """LP bounds of the held-out episodes of --bound-scenarios."""
    bound_scenarios: tuple[str, ...] = field(
        default=BOUND_SCENARIOS, metadata={"choices": tuple(SCENARIOS)}
    )
    """The scenarios whose bound is solved (manhattan61's is left out by default: hours of
    CPU a seed)."""
    workers: int = 1
    """Runs at a time (1: in this process; more: local processes)."""
    runs: str | None = field(default=None, metadata={"metavar": "DIR"})
    """Where the runs live (default OUT/runs); experiments sharing one reuse its runs."""
    progress: bool = True
    """Progress bars and one line per bound on stderr."""
    tensorboard: bool = False
    """Event files for TensorBoard of each learner's run, in its folder's tb/."""
    config: str | None = field(default=None, metadata={"metavar": "FILE.toml"})
    """Learner and env settings of every learner's runs, over its best configuration: a TOML
    file of [learner] and [env] tables, or a shipped one by name (docs/learners.md)."""
    set: tuple[str, ...] = field(default=(), metadata={"metavar": "KEY=VALUE", "append": True})
    """One setting over the file's and the best configuration's, e.g.
    learner.reward_scale=1 or env.observation=forecast (repeatable)."""

    def __post_init__(self) -> None:
        check_integer("seeds", self.seeds, 1, 1000)
        check_integer("weeks", self.weeks, 1, 10_000)
        check_integer("workers", self.workers, 1, 1024)
        for name in ("scenarios", "algorithms", "policies", "bound_scenarios"):
            object.__setattr__(self, name, tuple(dict.fromkeys(getattr(self, name))))
        if not self.scenarios:
            raise ConfigError("scenarios", "", f"at least one of {tuple(SCENARIOS)}")
        for option in ("scenarios", "bound_scenarios"):
            for name in getattr(self, option):
                check_choice(option, name, tuple(SCENARIOS))
        for algorithm in self.algorithms:
            check_choice("algorithms", algorithm, ALGORITHM_NAMES)
        fixed = fixed_policies()
        for policy in self.policies:
            check_choice("policies", policy, fixed)
        if not any(POLICIES[p].perfect_information for p in self.policies):
            references = [p for p in fixed if POLICIES[p].perfect_information]
            raise ConfigError(
                "policies", ",".join(self.policies), "a perfect-information reference among "
                f"them ({', '.join(references)}), whose result the others are read against",
            )  # fmt: skip
        if STAY not in self.policies:
            object.__setattr__(self, "policies", (STAY, *self.policies))
        object.__setattr__(self, "set", tuple(self.set))
        if "eval_weeks" in self.settings.learner_values():
            raise ConfigError(
                "learner.eval_weeks", self.settings.learner_values()["eval_weeks"],
                "left out: the held-out episodes are 0 .. --seeds - 1",
            )  # fmt: skip

    @functools.cached_property
    def settings(self) -> Settings:
        """The ``--config`` file's settings with each ``--set`` over them, read once."""
        from savmarl.policies.settings import read_settings

        return read_settings(self.config, self.set)

    @property
    def run_dir(self) -> Path:
        """The folder that holds the runs."""
        return Path(self.runs) if self.runs else Path(self.out) / "runs"


@dataclass(frozen=True)
class Entry:
    """One policy of one scenario as the benchmark plays it."""

    scenario: str
    policy: str
    """A baseline's registered name, or a learner's algorithm."""
    kind: str
    """``"learner"``, ``"baseline"`` or ``"reference"`` (perfect information)."""
    specs: tuple[RunSpec, ...]
    """A learner's runs, one a seed; a baseline's one run, which plays every held-out episode."""
    decision: str
    """The env decision it plays (`savmarl.envs.decisions`)."""
    network: str = ""
    """A learner's network (`savmarl.vocabulary.NETWORKS`); empty for a baseline."""


def scenario_args(args: Args, scenario: str) -> ExperimentArgs:
    """The options the runs of ``scenario`` are planned with: its protocol, the budgets."""
    from savmarl.experiments.common import ExperimentArgs

    return ExperimentArgs(
        out=args.out, scenario=scenario, seeds=args.seeds, weeks=args.weeks,
        workers=args.workers, progress=args.progress, tensorboard=args.tensorboard,
        runs=str(args.run_dir), protocol=SCENARIOS[scenario], config=args.config, set=args.set,
    )  # fmt: skip


def learner_choice(algorithm: str, env: EnvConfig) -> tuple[str, str, str]:
    """The decision, network and sharing ``algorithm`` is trained with: the learning env's
    and the defaults where its registry entry learns them, else the first it learns."""
    from savmarl.policies.config import LearnerConfig

    entry = ALGORITHMS[algorithm]
    defaults = {f.name: f.default for f in dataclasses.fields(LearnerConfig)}
    decision = env.decision if env.decision in entry.decisions else entry.decisions[0]
    network = defaults["network"]
    network = network if network in entry.networks else entry.networks[0]
    sharing = defaults["sharing"]
    sharing = sharing if sharing in entry.sharing else entry.sharing[0]
    return decision, network, sharing


def plan(args: Args) -> list[Entry]:
    """Every scenario's baselines (one run each) and learners (one run a seed)."""
    from savmarl.experiments.runs import RunSpec
    from savmarl.policies import policy_class
    from savmarl.policies.config import LearnerConfig
    from savmarl.policies.settings import best_config, read_settings

    default_network = LearnerConfig().network  # set only where it differs: the same run ids
    entries = []
    for scenario in args.scenarios:
        options = scenario_args(args, scenario)
        baseline_env = options.baseline_env()
        for policy in args.policies:
            # one run: its evaluation weeks are the held-out episodes, its own generator
            # seeded per episode (`runs.evaluation_policy_seed`)
            spec = RunSpec(
                "baseline", policy, env=baseline_env, seed=0, weeks=0, scenario=scenario,
                baseline_eval_weeks=args.seeds,
            )  # fmt: skip
            kind = "reference" if POLICIES[policy].perfect_information else "baseline"
            decision = getattr(policy_class(policy), "decision", baseline_env.decision)
            entries.append(Entry(scenario, policy, kind, (spec,), decision))
        for algorithm in args.algorithms:
            decision, network, sharing = learner_choice(algorithm, options.learning_env())
            # the algorithm's best verified configuration where one ships (what `savmarl
            # train ALGORITHM` trains), the experiment's own settings (--config, --set) over it
            shipped = read_settings(best_config(algorithm))
            given_env = args.settings.env_values()
            best_env = {k: v for k, v in shipped.env_values().items() if k not in given_env}
            env = options.learning_env(algorithm, decision=decision, **best_env)
            best = dict(shipped.learner_values())
            sharing = best.pop("sharing", sharing)
            settings = {**best, **dict(options.learner_settings(algorithm))}
            # evaluated on every held-out episode once, after the last training episode, or
            # every eval_every episodes where --config or --set asks (with validation
            # episodes, the network they choose is the one reported)
            every = args.settings.learner_values().get("eval_every", args.weeks)
            settings.update(eval_every=every, eval_weeks=args.seeds)
            if network != default_network:
                settings["network"] = network
            specs = []
            for seed in range(args.seeds):
                specs.append(RunSpec(
                    "train", algorithm, sharing=sharing, env=env, seed=seed, weeks=args.weeks,
                    scenario=scenario, learner=tuple(sorted(settings.items())),
                ))  # fmt: skip
            entries.append(Entry(scenario, algorithm, "learner", tuple(specs), decision, network))
    return entries


def objective_of(env: EnvConfig) -> str:
    """What a scenario's runs are judged on: profit where the env rewards it, else cost."""
    return PROFIT if env.reward == PROFIT else COST


def held_out_values(entry: Entry, run_dir: Path, objective: str, seeds: int) -> np.ndarray:
    """Per seed ``s``, the policy's cost or profit on held-out episode ``s``: a learner's
    from its run of seed ``s``, of the network it reports (its last, or the one its validation
    episodes chose); a baseline's from its run."""
    from savmarl.experiments.runs import EVALUATION, read_done
    from savmarl.policies.records import read_evaluations_csv

    values = []
    for seed in range(seeds):
        spec = entry.specs[seed] if entry.kind == "learner" else entry.specs[0]
        reported = read_done(spec, run_dir)["reported_after_week"]
        rows = read_evaluations_csv(run_dir / spec.run_id / EVALUATION)
        (row,) = [r for r in rows if r.after_week == reported and r.eval_week == seed]
        values.append(float(getattr(row, "profit" if objective == PROFIT else "total_cost")))
    return np.array(values)


def episode_bound_value(
    scenario_name: str, env: EnvConfig, seed: int, objective: str, folder: Path
) -> dict[str, Any]:
    """The LP bound of held-out episode ``seed`` under ``env``, kept in ``folder`` once
    solved: a bound of the same scenario, env, episode and step is read back, any other solved
    again. ``value`` is in the objective's own sense: a cost no policy goes under, or a profit
    no policy goes over."""
    from savmarl.envs.parallel import FleetPlannerParallelEnv
    from savmarl.policies.flow import network_step
    from savmarl.policies.flownet import Rules, bound_lp
    from savmarl.policies.seeds import evaluation_seed
    from savmarl.scenario import get_builtin

    scenario = get_builtin(scenario_name)
    config = env.replace(mask_mode="info")
    key = {"scenario": scenario.content_digest(), "env": config.as_dict(), "objective": objective,
           "env_seed": evaluation_seed(seed), "step_max_min": BOUND_STEP_MIN}  # fmt: skip
    digest = hashlib.sha256(json.dumps(key, sort_keys=True).encode()).hexdigest()[:10]
    path = folder / f"{scenario_name}-seed{seed}-{digest}.json"
    if path.is_file():
        kept = read_json(path, "a kept bound")
        if kept.get("key") == key:
            return kept
    # the episode's env reset as the evaluation resets it: the same clients, read ahead
    planner = FleetPlannerParallelEnv(scenario, config)
    planner.reset(seed=evaluation_seed(seed))
    sim = planner.core.sim
    steps = config.steps_per_episode
    bound = bound_lp(
        scenario, sim.upcoming_requests(steps), start_hour=sim.start_hour,
        step_min=network_step(sim.step_minutes, BOUND_STEP_MIN),
        rules=Rules.of(sim, objective), episode_min=steps * sim.step_minutes,
    )  # fmt: skip
    value = -bound.value if objective == PROFIT else bound.value  # it bounds minus the profit
    kept = {"key": key, "value": float(value), "seconds": float(bound.seconds),
            "step_min": int(bound.step_min), "columns": int(bound.columns)}  # fmt: skip
    write_json_atomic(path, kept)
    return kept


def _estimate(values: np.ndarray) -> dict[str, Any] | None:
    """Mean and 95% interval over seeds; None where a seed has no value (a zero gap)."""
    from savmarl.experiments.stats import estimate

    values = np.asarray(values, dtype=float)
    return estimate(values).as_dict() if values.size and np.isfinite(values).all() else None


def shares(
    values: dict[str, np.ndarray], objective: str, bound: np.ndarray | None,
    references: Sequence[str],
) -> dict[str, Any]:  # fmt: skip
    """Each policy's figures over seeds, paired by seed.

    ``values``: per policy, its cost or profit per seed (``stay`` and ``references`` among
    them). Under cost (the headroom's reading): the cost as a share of stay's, and the share
    of the gap from stay to the best reference, and to the bound, that it closes. Under profit
    (RL4AMOD's reading): the profit as a share of stay's, of the best reference's and of the
    bound's. The best reference is the perfect-information policy of the best mean.
    """
    lower_is_better = objective == COST
    pick = min if lower_is_better else max
    reference = pick(references, key=lambda p: values[p].mean())
    stay, best = values[STAY], values[reference]
    rows = dict(values)
    if bound is not None:
        rows[BOUND] = bound
    out: dict[str, Any] = {"reference": reference, "objective": objective, "policies": {}}
    with np.errstate(divide="ignore", invalid="ignore"):
        for name, value in rows.items():
            if lower_is_better:
                figures = {
                    "of_stay": 100.0 * value / stay,
                    "of_oracle": 100.0 * (stay - value) / (stay - best),
                    "of_bound": None if bound is None else 100.0 * (stay - value) / (stay - bound),
                    "gain": stay - value,
                }
            else:
                figures = {
                    "of_stay": 100.0 * value / stay,
                    "of_oracle": 100.0 * value / best,
                    "of_bound": None if bound is None else 100.0 * value / bound,
                    "gain": value - stay,
                }
            out["policies"][name] = {
                "value": _estimate(value),
                **{k: None if v is None else _estimate(v) for k, v in figures.items()},
            }
    return out


COLUMNS = (
    "scenario", "protocol", "objective", "policy", "kind", "decision", "network", "seeds",
    "reference", "value_mean", "value_ci95", "pct_of_stay_mean", "pct_of_stay_ci95",
    "pct_of_oracle_mean", "pct_of_oracle_ci95", "pct_of_bound_mean", "pct_of_bound_ci95",
    "gain_over_stay_mean", "gain_over_stay_ci95",
)  # fmt: skip
"""The columns of results.csv: one row per scenario and policy (and the bound)."""
EPISODE_COLUMNS = ("scenario", "policy", "seed", "env_seed", "objective", "value", "run_id")
"""The columns of episodes.csv: each policy's figure on each held-out episode."""
FIGURE_KEYS = (("value", "value"), ("pct_of_stay", "of_stay"), ("pct_of_oracle", "of_oracle"),
               ("pct_of_bound", "of_bound"), ("gain_over_stay", "gain"))  # fmt: skip


def main(args: Args) -> Path:
    """Run the benchmark into ``args.out`` and return the path of its report."""
    from savmarl.experiments.backends import run_specs
    from savmarl.io import make_folder, remove_stale_temporaries
    from savmarl.policies.seeds import evaluation_seed

    out = make_folder(Path(args.out))
    remove_stale_temporaries(out)
    bounds_folder = make_folder(out / FOLDER_BOUNDS)
    entries = plan(args)
    run_specs(
        [spec for entry in entries for spec in entry.specs], args.run_dir,
        workers=args.workers, progress=args.progress, tensorboard=args.tensorboard,
    )  # fmt: skip
    run_dir = args.run_dir.resolve()
    summary, episode_rows, result_rows = {}, [], []
    for scenario in args.scenarios:
        env = scenario_args(args, scenario).baseline_env()
        objective = objective_of(env)
        mine = [e for e in entries if e.scenario == scenario]
        values = {e.policy: held_out_values(e, run_dir, objective, args.seeds) for e in mine}
        bound = None
        if args.bound and scenario in args.bound_scenarios:
            solved = []
            for seed in range(args.seeds):
                kept = episode_bound_value(scenario, env, seed, objective, bounds_folder)
                solved.append(kept["value"])
                if args.progress:
                    print(f"benchmark: {scenario} bound of episode {seed}: {kept['value']:,.0f} "
                          f"({kept['seconds']:.0f} s of CPU)", file=sys.stderr)  # fmt: skip
            bound = np.array(solved)
        references = [e.policy for e in mine if e.kind == "reference"]
        cell = shares(values, objective, bound, references)
        cell["protocol"] = SCENARIOS[scenario]
        cell["kinds"] = {e.policy: e.kind for e in mine}
        summary[scenario] = cell
        for entry in mine:
            for seed, value in enumerate(values[entry.policy]):
                spec = entry.specs[seed] if entry.kind == "learner" else entry.specs[0]
                episode_rows.append([scenario, entry.policy, seed, evaluation_seed(seed),
                                     objective, value, spec.run_id])  # fmt: skip
        if bound is not None:
            for seed, value in enumerate(bound):
                episode_rows.append(
                    [scenario, BOUND, seed, evaluation_seed(seed), objective, value, ""]
                )
        kinds = {e.policy: e for e in mine}
        for name, figures in cell["policies"].items():
            entry = kinds.get(name)
            row = {
                "scenario": scenario, "protocol": SCENARIOS[scenario] or "", "objective":
                objective, "policy": name, "kind": entry.kind if entry else BOUND,
                "decision": entry.decision if entry else "", "network": entry.network if entry
                else "", "seeds": args.seeds, "reference": cell["reference"],
            }  # fmt: skip
            for column, key in FIGURE_KEYS:
                estimate = figures[key]
                row[f"{column}_mean"] = "" if estimate is None else estimate["mean"]
                ci95 = None if estimate is None else estimate["ci95"]
                row[f"{column}_ci95"] = "" if ci95 is None else ci95
            result_rows.append([row[c] for c in COLUMNS])
    write_csv_atomic(out / "episodes.csv", EPISODE_COLUMNS, episode_rows)
    write_csv_atomic(out / "results.csv", COLUMNS, result_rows)
    write_json_atomic(out / "summary.json", summary)
    figure = plot_shares(summary, out / FIGURE)
    return write_text_atomic(out / "report.md", report(args, summary, entries, figure.name))


def plot_shares(summary: dict[str, Any], path: Path) -> Path:
    """One panel a scenario: each policy's "% of the oracle" with its 95% interval."""
    from savmarl.experiments.figures import figure_bytes, pyplot

    plt = pyplot()
    names = list(summary)
    columns = min(3, len(names))
    rows = math.ceil(len(names) / columns)
    height = max(2.6, 0.22 * max(len(c["policies"]) for c in summary.values()) + 1.0)
    figure, axes = plt.subplots(
        rows, columns, figsize=(4.6 * columns, height * rows), squeeze=False
    )
    for ax in axes.flat[len(names) :]:
        ax.set_visible(False)
    for ax, name in zip(axes.flat, names, strict=False):
        cell = summary[name]
        shown = [(p, f["of_oracle"]) for p, f in cell["policies"].items()
                 if f["of_oracle"] is not None]  # fmt: skip
        y = np.arange(len(shown))
        ax.barh(
            y, [e["mean"] for _, e in shown], xerr=[e["ci95"] or 0.0 for _, e in shown],
            capsize=2, color=[COLOURS.get(cell["kinds"].get(p, BOUND), "tab:gray") if p != STAY
                              else "tab:gray" for p, _ in shown],
        )  # fmt: skip
        ax.set_yticks(y, [p for p, _ in shown], fontsize=7)
        ax.invert_yaxis()
        ax.axvline(100.0, color="black", linewidth=0.8)
        ax.axvline(0.0, color="black", linewidth=0.5)
        reading = "gap to it closed" if cell["objective"] == COST else "profit"
        ax.set_title(f"{name}: % of {cell['reference']} ({reading})", fontsize=8)
        ax.tick_params(axis="x", labelsize=7)
    from matplotlib.patches import Patch

    keys = [("learner", "learners"), ("baseline", "baselines"), ("reference", "references"),
            (BOUND, "stay, the bound")]  # fmt: skip
    figure.legend(
        [Patch(color=COLOURS[k]) for k, _ in keys], [t for _, t in keys], fontsize=7,
        loc="lower center", ncol=len(keys), frameon=False,
    )  # fmt: skip
    figure.tight_layout(rect=(0.0, 0.5 / (height * rows), 1.0, 1.0))  # room for the legend
    return write_bytes_atomic(path, figure_bytes(figure))


def _cell(estimate: dict | None, digits: int = 1) -> str:
    from savmarl.experiments.headroom import ci_text

    return ci_text(estimate, digits=digits)


def report(args: Args, summary: dict[str, Any], entries: list[Entry], figure: str) -> str:
    """The report: the budget, how to read the table, and the table."""
    from savmarl.experiments.tables import markdown_table

    header = ["scenario", "objective", "policy", "kind", "cost or profit ($/episode)",
              "% of stay", "% of the oracle", "% of the bound",
              "saves over stay ($/episode)"]  # fmt: skip
    kinds = {(e.scenario, e.policy): e for e in entries}
    rows = []
    for scenario, cell in summary.items():
        for name, figures in cell["policies"].items():
            entry = kinds.get((scenario, name))
            kind = BOUND if entry is None else entry.kind
            if entry is not None and entry.kind == "learner":
                kind = f"learner ({entry.decision}, {entry.network})"
            if name == cell["reference"]:
                kind += ", the oracle"
            rows.append([
                scenario, cell["objective"], name, kind, _cell(figures["value"], 0),
                _cell(figures["of_stay"]), _cell(figures["of_oracle"]),
                _cell(figures["of_bound"]), _cell(figures["gain"], 0),
            ])  # fmt: skip
    unbounded = [s for s in args.scenarios if not (args.bound and s in args.bound_scenarios)]
    bound_note = (
        f"The bound was not solved on {', '.join(unbounded)} (`--bound-scenarios`)."
        if unbounded else "The bound was solved on every scenario."
    )  # fmt: skip
    learners = ", ".join(args.algorithms) or "none"
    given = ([f"`--config {args.config}`"] if args.config else []) + [
        f"`--set {item}`" for item in args.set
    ]
    settings_note = f" Over each learner's best configuration: {', '.join(given)}." if given else ""
    every = args.settings.learner_values().get("eval_every")
    evaluated = (
        f"every {every} episodes, the network the validation episodes chose reported"
        if every is not None else "once"
    )  # fmt: skip
    return f"""# The benchmark: every learner and baseline against stay, the oracle and the bound

Budget: {args.seeds} seed(s), learners ({learners}) trained {args.weeks} episode(s) a seed
(a week under the study's protocol, 20 steps under RL4AMOD's), then evaluated greedily
{evaluated}.{settings_note}
Seed s is held-out episode s (env seed 2**32 + s), which no training episode uses; every policy
meets its clients, and its bound is solved on them. Mean ± 95% interval over seeds; every share
and saving is taken per seed, then averaged.

- **cost** (atlanta21, manhattan61: the study's week, lower is better): "% of stay" is the cost
  as a share of stay's; "% of the oracle" the share of the gap from stay to the best
  perfect-information reference that the policy closes; "% of the bound" the same against the
  LP bound, which no policy goes under.
- **profit** (RL4AMOD's cities under its protocol, higher is better): each share is the profit
  as a share of stay's, the best reference's and the bound's (a profit no policy goes over).

The oracle is the perfect-information reference of the best mean on each scenario; it is no
optimum, so a baseline may exceed 100%. {bound_note} A dash: no figure (no bound, or a seed
where stay and the oracle tie).

{markdown_table(header, rows, left=4)}

![% of the oracle by scenario]({figure})
"""
