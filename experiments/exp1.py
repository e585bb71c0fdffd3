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
from savmarl.io import write_json_atomic, write_text_atomic
from savmarl.policies import fixed_policies
from savmarl.validation import check_choice
from savmarl.vocabulary import STUDY_ALGORITHMS as ALGORITHMS

if TYPE_CHECKING:  # report, runs and stats load the envs and scipy: imported where used
    from savmarl.experiments.report import Results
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

    algorithms: tuple[str, ...] = field(default=ALGORITHMS, metadata={"choices": ALGORITHMS})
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
            check_choice("algorithms", algorithm, ALGORITHMS)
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
    from savmarl.experiments.report import Results

    out = prepare(args)
    arms = build_arms(args)
    results = Results.read(run_arms(args, arms, "exp1"))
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
    headline, headline_json = evaluation_section(evaluations, results.arms, None)
    tail = min(TAIL_WEEKS, args.weeks)
    near = lambda a: label(a, "nearest", args.k)  # noqa: E731
    every = lambda a: label(a, "all", args.k)  # noqa: E731

    study, honest, study_json, honest_json = [], [], [], []
    for algorithm in args.algorithms:
        a, b = results.final(near(algorithm)), results.final(every(algorithm))
        best_near, best_all = best_of_first(a, BEST_SEEDS), best_of_first(b, BEST_SEEDS)
        gain = improvement(best_near, best_all)
        study.append([NAMES[algorithm], number(best_all), number(best_near), number(gain, 2)])
        study_json.append(
            {
                "algorithm": algorithm,
                "all_zones": best_all,
                "nearest": best_near,
                "improvement_pct": gain,
            }
        )
        tail_a = results.tail(near(algorithm), "reward", tail)
        tail_b = results.tail(every(algorithm), "reward", tail)
        paired = estimate([improvement(x, y) for x, y in zip(a, b, strict=True)])
        paired_tail = estimate([improvement(x, y) for x, y in zip(tail_a, tail_b, strict=True)])
        honest.append(
            [
                NAMES[algorithm],
                interval(estimate(b)),
                interval(estimate(a)),
                interval(paired, 2, sign=True),
                interval(estimate(tail_b)),
                interval(estimate(tail_a)),
                interval(paired_tail, 2, sign=True),
            ]
        )
        honest_json.append(
            {
                "algorithm": algorithm,
                "all_zones": estimate(b).as_dict(),
                "nearest": estimate(a).as_dict(),
                "improvement_pct": paired.as_dict(),
                f"all_zones_last_{tail}": estimate(tail_b).as_dict(),
                f"nearest_last_{tail}": estimate(tail_a).as_dict(),
                f"improvement_pct_last_{tail}": paired_tail.as_dict(),
            }
        )

    panels = {NAMES[a]: [every(a), near(a)] for a in args.algorithms}
    plot_learning_curves(
        results,
        panels,
        out / "learning_curves.png",
        title=f"exp1 on {results.first(results.arms[0], 'scenario')}: training weeks",
    )
    plot_component_costs(results, results.arms, out / "component_costs.png", tail=tail)

    week = args.weeks
    space = action_name("nearest", args.k)
    scenario = results.first(results.arms[0], "scenario")
    summary = {
        "experiment": "exp1",
        "evaluation": headline_json,
        "scenario": scenario,
        "budget": {"weeks": args.weeks, "seeds": args.seeds, "k": args.k, "tail_weeks": tail},
        "improvement": "(a - b) / |b| * 100 of the weekly reward; positive: a is better",
        "study_table": study_json,
        "honest_table": honest_json,
        "arms": {arm: arm_summary(results, arm, tail) for arm in results.arms},
    }
    write_json_atomic(out / "summary.json", summary)
    honest_header = [
        "algorithm", f"all zones, week {week}", f"{space}, week {week}", "improvement (%)",
        f"all zones, last {tail}", f"{space}, last {tail}", f"improvement, last {tail} (%)",
    ]  # fmt: skip
    report = f"""# exp1: "all zones" against "{space}" on {scenario}

{args.seeds} seeds x {args.weeks} training weeks per run.

## Evaluation (the headline)

{headline}
## Training weeks

The sections below are the training weeks, under exploration (DQN) or sampled actions
(REINFORCE), as the study reported them. The weekly reward is the sum of the env's hourly
rewards over a week (higher is better). Improvement is (nearest - all) / |all| x 100.

### Training week {week}, the study's protocol (best of seeds 0 and 1)

{markdown_table(["algorithm", "all zones", space, "improvement (%)"], study)}

### Training week {week} and the last {tail} weeks, mean ± 95% interval over {args.seeds} seeds

The improvement is computed per seed (both action spaces see the same clients) and then
averaged.

{markdown_table(honest_header, honest)}

### Every KPI, mean of the last {tail} training weeks and the seeds

{markdown_table(KPI_HEADER, kpi_rows(results, results.arms, tail))}

![training curves](learning_curves.png)

![component costs](component_costs.png)
"""
    return write_text_atomic(out / "report.md", report)
