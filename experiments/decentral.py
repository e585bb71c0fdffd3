"""The design's comparison: the centralised planner against decentralised zone agents.

Recipe: train each learner three ways, under the same budget (the same weeks, hence the same
hourly steps and the same clients): the study's centralised planner (one network, one head
per zone), parameter-shared zone agents (one network applied to every zone) and independent
per-zone learners (one network per zone). Report the mean and 95% interval over seeds and
each decentralised variant's improvement over the centralised planner.

    savmarl experiment decentral --out runs/decentral [--algorithms dqn] [--seeds 5]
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
from savmarl.policies import fixed_policies
from savmarl.policies.algorithms import ALGORITHM_NAMES, STUDY_ALGORITHMS
from savmarl.validation import check_choice
from savmarl.vocabulary import ACTION_KINDS, SHARING

if TYPE_CHECKING:  # the report's modules and the runs load the envs: imported where used
    from savmarl.experiments.report import ReportSpec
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

    algorithms: tuple[str, ...] = field(
        default=STUDY_ALGORITHMS, metadata={"choices": ALGORITHM_NAMES}
    )
    """The learners: the study's three (dqn, ddqn, reinforce) by default; ppo (its actor
    shared as each variant says, one critic of the global state) and vdn too."""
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
            check_choice("algorithms", algorithm, ALGORITHM_NAMES)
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
    from savmarl.experiments.report import write_report
    from savmarl.experiments.results import Results

    out = prepare(args)
    arms = build_arms(args)
    results = Results.read(run_arms(args, arms, "decentral"))
    return write_report(report_spec(args), results, out)


def report_spec(args: Args) -> ReportSpec:
    """Every variant of each learner against its centralised planner, on the training weeks."""
    from savmarl.experiments.report import (
        BEST_BASELINE,
        MEAN_OVER_SEEDS,
        Comparison,
        ReportSpec,
        Table,
        best,
        gain,
        mean,
    )

    versus = "improvement_over_centralised_pct"
    return ReportSpec(
        experiment="decentral",
        title="decentral: centralised planner against zone agents on "
        f'"{action_name(args.actions, args.k)}", {{scenario}}',
        comparisons=[
            Comparison(
                label(a, s),
                label(a, "centralised"),
                (NAMES[a], SHARING_NAMES[s]),
                {"algorithm": a, "sharing": s},
            )
            for a in args.algorithms
            for s in args.sharing
        ],
        tables=[
            Table(
                "table",
                MEAN_OVER_SEEDS,
                ("algorithm", "sharing"),
                (
                    mean("week {week}", "reward"),
                    gain("improvement (%)", versus),
                    mean("last {tail} weeks", "reward_last_{tail}", tail=True),
                    gain("improvement, last {tail} (%)", versus + "_last_{tail}", tail=True),
                    best("week {week}, best of {best}", "reward_best_of_{best}"),
                ),
            ),
        ],
        panels={NAMES[a]: [label(a, s) for s in args.sharing] for a in args.algorithms},
        # the headline's reference: the first learner's centralised planner
        headline=(label(args.algorithms[0], "centralised"), BEST_BASELINE),
        intro="""\
The sections below are the training weeks, under exploration (DQN) or sampled actions
(REINFORCE). The weekly reward is the sum of the env's hourly rewards over a week (higher is
better). Improvement over the centralised planner is (variant - centralised) / |centralised| x
100, computed per seed and then averaged.""",
        improvement_over="the centralised planner",
        seeds=args.seeds,
        weeks=args.weeks,
        tail=min(TAIL_WEEKS, args.weeks),
        best_seeds=BEST_SEEDS,
        budget={"actions": args.actions, "k": args.k, **args.env_budget()},
        env_note=args.env_note(),
        budget_note=": every variant gets the same budget of\n"
        "hourly steps and sees the same clients",
    )
