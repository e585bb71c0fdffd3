"""The design's comparison: the centralised planner against decentralised zone agents.

Recipe: train each learner three ways, under the same budget (the same weeks, hence the same
hourly steps and the same clients): the study's centralised planner (one network, one head
per zone), parameter-shared zone agents (one network applied to every zone) and independent
per-zone learners (one network per zone). Report the mean and 95% interval over seeds and
each decentralised variant's improvement over the centralised planner.

    savmarl experiment decentral --out runs/decentral [--algorithms dqn,reinforce] [--seeds 5]
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

from savmarl.errors import ConfigError
from savmarl.experiments.common import (
    BEST_SEEDS,
    NAMES,
    QUICK_BUDGET,
    SIDE_BASELINES,
    TAIL_WEEKS,
    ExperimentArgs,
    action_name,
    baseline_arm,
    check_baselines,
    prepare,
    run_arms,
)
from savmarl.io import write_json_atomic, write_text_atomic
from savmarl.policies import fixed_policies
from savmarl.validation import check_choice
from savmarl.vocabulary import ACTION_KINDS, ALGORITHMS, SHARING

if TYPE_CHECKING:  # report, runs and stats load the envs and scipy: imported where used
    from savmarl.experiments.report import Results
    from savmarl.experiments.runs import Arm

QUICK = QUICK_BUDGET
HELP = "the centralised planner against decentralised zone agents"
DESCRIPTION = (
    "The centralised planner against parameter-shared zone agents and independent per-zone "
    "learners, under the same budget of weeks."
)
SHARING_NAMES = {
    "centralised": "centralised planner",
    "shared": "shared zone agents",
    "independent": "independent zone learners",
}


@dataclass(frozen=True)
class Args(ExperimentArgs):
    """decentral's options."""

    algorithms: tuple[str, ...] = field(default=("dqn",), metadata={"choices": ALGORITHMS})
    """The learners: dqn by default; ddqn, reinforce, ppo (its actor shared as each variant
    says, one critic of the global state) and vdn too."""
    sharing: tuple[str, ...] = field(default=SHARING, metadata={"choices": SHARING})
    """The variants; the centralised planner, the reference, is always included."""
    actions: str = field(default="nearest", metadata={"choices": ACTION_KINDS})
    """The action space: the k nearest zones, or all zones."""
    baselines: tuple[str, ...] = field(
        default=SIDE_BASELINES, metadata={"choices": tuple(fixed_policies())}
    )
    """Fixed policies simulated on the learners' weeks and evaluation weeks, for the
    headline's best baseline."""
    k: int = 4
    """Zones per nearest action."""

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.seeds < BEST_SEEDS:
            raise ConfigError("seeds", self.seeds, f"at least {BEST_SEEDS} (the best of 2)")
        for algorithm in self.algorithms:
            check_choice("algorithms", algorithm, ALGORITHMS)
        check_baselines("baselines", self.baselines)
        for sharing in self.sharing:
            check_choice("sharing", sharing, SHARING)
        if "centralised" not in self.sharing:
            object.__setattr__(self, "sharing", ("centralised", *self.sharing))
        check_choice("actions", self.actions, ACTION_KINDS)


def label(algorithm: str, sharing: str) -> str:
    """An arm's name in the tables: "DQN, shared zone agents"."""
    return f"{NAMES[algorithm]}, {SHARING_NAMES[sharing]}"


def build_arms(args: Args) -> list[Arm]:
    """Every (algorithm, sharing, seed) training run, then the baselines' runs."""
    from savmarl.experiments.runs import Arm, RunSpec

    return [
        Arm(
            label(algorithm, sharing),
            RunSpec(
                "train",
                algorithm,
                sharing=sharing,
                env=args.learning_env(algorithm, actions=args.actions, k=args.k),
                seed=seed,
                weeks=args.weeks,
                scenario=args.scenario,
                learner=args.learner_settings(algorithm),
            ),
        )
        for algorithm in args.algorithms
        for sharing in args.sharing
        for seed in range(args.seeds)
    ] + [
        baseline_arm(args, policy, seed, actions=args.actions, k=args.k)
        for policy in args.baselines
        for seed in range(args.seeds)
    ]


def main(args: Args) -> Path:
    """Run the comparison into ``args.out`` and return the path of its report."""
    from savmarl.experiments.report import Results

    out = prepare(args)
    arms = build_arms(args)
    results = Results.read(run_arms(args, arms, "decentral"))
    return write_report(results, args, out)


def write_report(results: Results, args: Args, out: Path) -> Path:
    """Tables, figures, summary.json and report.md, from ``results.csv`` (the training weeks)
    and ``evaluation.csv`` (the headline: the greedy evaluation each run reports) alone."""
    from savmarl.experiments.report import (
        KPI_HEADER,
        Evaluations,
        arm_summary,
        best_of_first,
        evaluation_section,
        interval,
        kpi_rows,
        markdown_table,
        number,
        plot_component_costs,
        plot_learning_curves,
    )
    from savmarl.experiments.stats import estimate, improvement

    evaluations = Evaluations.read(out / "evaluation.csv")
    centralised = label(args.algorithms[0], "centralised")
    headline, headline_json = evaluation_section(evaluations, results.arms, centralised)
    tail = min(TAIL_WEEKS, args.weeks)
    week = args.weeks
    rows, table_json = [], []
    for algorithm in args.algorithms:
        reference = results.final(label(algorithm, "centralised"))
        reference_tail = results.tail(label(algorithm, "centralised"), "reward", tail)
        for sharing in args.sharing:
            arm = label(algorithm, sharing)
            final, last = results.final(arm), results.tail(arm, "reward", tail)
            paired = estimate([improvement(a, b) for a, b in zip(final, reference, strict=True)])
            paired_tail = estimate(
                [improvement(a, b) for a, b in zip(last, reference_tail, strict=True)]
            )
            is_reference = sharing == "centralised"
            rows.append(
                [
                    NAMES[algorithm],
                    SHARING_NAMES[sharing],
                    interval(estimate(final)),
                    "" if is_reference else interval(paired, 2, sign=True),
                    interval(estimate(last)),
                    "" if is_reference else interval(paired_tail, 2, sign=True),
                    number(best_of_first(final, BEST_SEEDS)),
                ]
            )
            table_json.append(
                {
                    "algorithm": algorithm,
                    "sharing": sharing,
                    "reward": estimate(final).as_dict(),
                    "improvement_over_centralised_pct": paired.as_dict(),
                    f"reward_last_{tail}": estimate(last).as_dict(),
                    f"improvement_over_centralised_pct_last_{tail}": paired_tail.as_dict(),
                    f"reward_best_of_{BEST_SEEDS}": best_of_first(final, BEST_SEEDS),
                }
            )

    scenario = results.first(results.arms[0], "scenario")
    panels = {NAMES[a]: [label(a, s) for s in args.sharing] for a in args.algorithms}
    plot_learning_curves(
        results,
        panels,
        out / "learning_curves.png",
        title=f"decentral on {scenario}: training weeks",
    )
    plot_component_costs(results, results.arms, out / "component_costs.png", tail=tail)
    space = action_name(args.actions, args.k)
    summary = {
        "experiment": "decentral",
        "evaluation": headline_json,
        "scenario": scenario,
        "budget": {
            "weeks": args.weeks,
            "seeds": args.seeds,
            "actions": args.actions,
            "k": args.k,
            "tail_weeks": tail,
        },
        "improvement": "(a - b) / |b| * 100 of the weekly reward, b = the centralised "
        "planner; positive: a is better",
        "table": table_json,
        "arms": {arm: arm_summary(results, arm, tail) for arm in results.arms},
    }
    write_json_atomic(out / "summary.json", summary)
    header = [
        "algorithm",
        "sharing",
        f"week {week}",
        "improvement (%)",
        f"last {tail} weeks",
        f"improvement, last {tail} (%)",
        f"week {week}, best of {BEST_SEEDS}",
    ]
    report = f"""# decentral: centralised planner against zone agents on "{space}", {scenario}

{args.seeds} seeds x {args.weeks} training weeks per run: every variant gets the same budget of
hourly steps and sees the same clients.

## Evaluation (the headline)

{headline}
## Training weeks

The sections below are the training weeks, under exploration (DQN) or sampled actions
(REINFORCE). The weekly reward is the sum of the env's hourly rewards over a week (higher is
better). Improvement over the centralised planner is (variant - centralised) / |centralised| x
100, computed per seed and then averaged.

### Training week {week} and the last {tail} weeks, mean ± 95% interval over {args.seeds} seeds

{markdown_table(header, rows, left=2)}

### Every KPI, mean of the last {tail} training weeks and the seeds

{markdown_table(KPI_HEADER, kpi_rows(results, results.arms, tail))}

![training curves](learning_curves.png)

![component costs](component_costs.png)
"""
    return write_text_atomic(out / "report.md", report)
