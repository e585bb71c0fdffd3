"""Experiment 1 of the study: the "all zones" and "4 nearest" action spaces, for each learner.

Recipe: train DQN, DDQN and REINFORCE (centralised, the study's planner) under both action
spaces for ``weeks`` weeks and ``seeds`` seeds; report the study's protocol (the best of the
first two seeds, week by week) next to the mean and 95% interval over all seeds.

    savmarl experiment exp1 --out runs/exp1 [--seeds 5] [--weeks 100] [--workers 2]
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
from savmarl.policies.algorithms import STUDY_ALGORITHMS
from savmarl.validation import check_choice

if TYPE_CHECKING:  # the report's modules and the runs load the envs: imported where used
    from savmarl.experiments.report import ReportSpec
    from savmarl.experiments.runs import Arm

SPACES = ("all", "nearest")
QUICK = QUICK_BUDGET
HELP = 'the study\'s experiment 1: "all zones" against "4 nearest"'
DESCRIPTION = (
    'The study\'s experiment 1: DQN, DDQN and REINFORCE under the "all zones" and "4 nearest" '
    "action spaces; the week-100 table (best of 2 seeds, as in the study) and the mean with a "
    "95% interval over all seeds."
)


@dataclass(frozen=True)
class Args(ExperimentArgs):
    """exp1's options."""

    algorithms: tuple[str, ...] = field(
        default=STUDY_ALGORITHMS, metadata={"choices": STUDY_ALGORITHMS}
    )
    """The learners."""
    baselines: tuple[str, ...] = field(
        default=SIDE_BASELINES, metadata={"choices": tuple(fixed_policies())}
    )
    """Fixed policies simulated on the learners' weeks and evaluation weeks, for the
    headline's best baseline."""
    k: int = 4
    """Zones per nearest action (the study's 4)."""

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.seeds < BEST_SEEDS:
            raise ConfigError("seeds", self.seeds, f"at least {BEST_SEEDS} (the best of 2)")
        for algorithm in self.algorithms:
            check_choice("algorithms", algorithm, STUDY_ALGORITHMS)
        check_baselines("baselines", self.baselines)


def label(algorithm: str, actions: str, k: int) -> str:
    """An arm's name in the tables: "DQN, all zones"."""
    return f"{NAMES[algorithm]}, {action_name(actions, k)}"


def build_arms(args: Args) -> list[Arm]:
    """Every (algorithm, action space, seed) training run, then the baselines' runs."""
    from savmarl.experiments.runs import Arm, RunSpec

    return [
        Arm(
            label(algorithm, actions, args.k),
            RunSpec(
                "train",
                algorithm,
                env=args.learning_env(algorithm, actions=actions, k=args.k),
                seed=seed,
                weeks=args.weeks,
                scenario=args.scenario,
                learner=args.learner_settings(algorithm),
            ),
        )
        for algorithm in args.algorithms
        for actions in SPACES
        for seed in range(args.seeds)
    ] + [
        baseline_arm(args, policy, seed, actions="nearest", k=args.k)
        for policy in args.baselines
        for seed in range(args.seeds)
    ]


def main(args: Args) -> Path:
    """Run experiment 1 into ``args.out`` and return the path of its report."""
    from savmarl.experiments.report import write_report
    from savmarl.experiments.results import Results

    out = prepare(args)
    arms = build_arms(args)
    results = Results.read(run_arms(args, arms, "exp1"))
    return write_report(report_spec(args), results, out)


def report_spec(args: Args) -> ReportSpec:
    """Each learner's "4 nearest" against its "all zones", on the training weeks."""
    from savmarl.experiments.report import (
        BEST_BASELINE,
        MEAN_OVER_SEEDS,
        STUDY_PROTOCOL,
        Comparison,
        ReportSpec,
        Table,
        best,
        best_gain,
        gain,
        mean,
    )

    space = action_name("nearest", args.k)
    comparisons = [
        Comparison(label(a, "nearest", args.k), label(a, "all", args.k), (NAMES[a],),
                   {"algorithm": a})
        for a in args.algorithms
    ]  # fmt: skip
    return ReportSpec(
        experiment="exp1",
        title=f'exp1: "all zones" against "{space}" on {{scenario}}',
        comparisons=comparisons,
        tables=[
            Table(
                "study_table",
                STUDY_PROTOCOL,
                ("algorithm",),
                (
                    best("all zones", "all_zones", side="against"),
                    best(space, "nearest"),
                    best_gain("improvement (%)", "improvement_pct", sign=False),
                ),
            ),
            Table(
                "honest_table",
                MEAN_OVER_SEEDS,
                ("algorithm",),
                (
                    mean("all zones, week {week}", "all_zones", side="against"),
                    mean(f"{space}, week {{week}}", "nearest"),
                    gain("improvement (%)", "improvement_pct"),
                    mean(
                        "all zones, last {tail}", "all_zones_last_{tail}", side="against", tail=True
                    ),
                    mean(f"{space}, last {{tail}}", "nearest_last_{tail}", tail=True),
                    gain("improvement, last {tail} (%)", "improvement_pct_last_{tail}", tail=True),
                ),
                note="The improvement is computed per seed (both action spaces see the same "
                "clients) and then\naveraged.",
            ),
        ],
        panels={NAMES[c.keys["algorithm"]]: [c.against, c.arm] for c in comparisons},
        headline=(BEST_BASELINE,),
        intro="""\
The sections below are the training weeks, under exploration (DQN) or sampled actions
(REINFORCE), as the study reported them. The weekly reward is the sum of the env's hourly
rewards over a week (higher is better). Improvement is (nearest - all) / |all| x 100.""",
        improvement_over=None,
        seeds=args.seeds,
        weeks=args.weeks,
        tail=min(TAIL_WEEKS, args.weeks),
        best_seeds=BEST_SEEDS,
        budget={"k": args.k, **args.env_budget()},
        env_note=args.env_note(),
    )
