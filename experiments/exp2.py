"""Experiment 2 of the study: imbalance relocation against the three learners on "4 nearest".

Recipe: train DQN, DDQN and REINFORCE on "4 nearest" and evaluate the baselines (imbalance,
the study's reference, plus LP rebalancing and stay) week by week on the very weeks the
learners train on; report the study's protocol (best of two seeds) and the mean and 95%
interval over all seeds, with each method's improvement over imbalance.

    savmarl experiment exp2 --out runs/exp2 [--seeds 5] [--weeks 100] [--workers 2]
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
    TAIL_WEEKS,
    ExperimentArgs,
    action_name,
    baseline_arm,
    check_baselines,
    prepare,
    run_arms,
)
from savmarl.io import write_json_atomic, write_text_atomic
from savmarl.policies import POLICIES, fixed_policies
from savmarl.validation import check_choice
from savmarl.vocabulary import ALGORITHMS, STUDY_ALGORITHMS

if TYPE_CHECKING:  # report, runs and stats load the envs and scipy: imported where used
    from savmarl.experiments.report import Results
    from savmarl.experiments.runs import Arm

BASELINES = ("imbalance", "lp", "stay")
REFERENCE = "imbalance"
QUICK = QUICK_BUDGET
HELP = "the study's experiment 2: imbalance against the learners"
DESCRIPTION = (
    "The study's experiment 2: imbalance relocation against DQN, DDQN and REINFORCE on "
    '"4 nearest", with LP rebalancing and stay as references; baselines are evaluated on the '
    "very weeks the learners train on."
)


@dataclass(frozen=True)
class Args(ExperimentArgs):
    """exp2's options."""

    algorithms: tuple[str, ...] = field(default=STUDY_ALGORITHMS, metadata={"choices": ALGORITHMS})
    """The learners: the study's three by default; ppo and vdn too."""
    baselines: tuple[str, ...] = field(
        default=BASELINES, metadata={"choices": tuple(fixed_policies())}
    )
    """Fixed policies; imbalance, the study's reference, is always included."""
    references: tuple[str, ...] = field(default=(), metadata={"choices": tuple(fixed_policies())})
    """Planners played on the evaluation weeks only, with no training weeks, e.g. mpc,oracle
    (the headroom's references; a planner that draws nothing, as the oracle, plays once)."""
    k: int = 4
    """Zones per nearest action (the study's 4)."""

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.seeds < BEST_SEEDS:
            raise ConfigError("seeds", self.seeds, f"at least {BEST_SEEDS} (the best of 2)")
        for algorithm in self.algorithms:
            check_choice("algorithms", algorithm, ALGORITHMS)
        check_baselines("baselines", self.baselines)
        if REFERENCE not in self.baselines:
            object.__setattr__(self, "baselines", (REFERENCE, *self.baselines))
        check_baselines("references", self.references)
        for policy in self.references:
            if policy in self.baselines:
                raise ConfigError("references", policy, "a policy not among --baselines")


def build_arms(args: Args) -> list[Arm]:
    """The reference first, then the learners, then the other baselines; all seeds of each."""
    from savmarl.experiments.runs import Arm, RunSpec

    def baseline(policy: str, seed: int, weeks: int | None = None) -> Arm:
        return baseline_arm(args, policy, seed, weeks, k=args.k)

    def learner(algorithm: str, seed: int) -> Arm:
        spec = RunSpec(
            "train", algorithm, env=args.learning_env(algorithm, k=args.k), seed=seed,
            weeks=args.weeks, scenario=args.scenario, learner=args.learner_settings(algorithm),
        )  # fmt: skip
        return Arm(NAMES[algorithm], spec)

    seeds = range(args.seeds)
    others = [p for p in args.baselines if p != REFERENCE]  # REFERENCE is its own label
    return (
        [baseline(REFERENCE, s) for s in seeds]
        + [learner(a, s) for a in args.algorithms for s in seeds]
        + [baseline(p, s) for p in others for s in seeds]
        + [
            baseline(p, s, weeks=0)
            for p in args.references
            for s in (seeds if POLICIES[p].draws else range(1))
        ]
    )


def main(args: Args) -> Path:
    """Run experiment 2 into ``args.out`` and return the path of its report."""
    from savmarl.experiments.report import Results

    out = prepare(args)
    arms = build_arms(args)
    results = Results.read(run_arms(args, arms, "exp2"))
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
    headline, headline_json = evaluation_section(evaluations, results.arms, REFERENCE)
    tail = min(TAIL_WEEKS, args.weeks)
    week = args.weeks
    reference = results.final(REFERENCE)
    reference_tail = results.tail(REFERENCE, "reward", tail)
    best_reference = best_of_first(reference, BEST_SEEDS)

    study, honest, study_json, honest_json = [], [], [], []
    for arm in results.arms:
        final, last = results.final(arm), results.tail(arm, "reward", tail)
        best = best_of_first(final, BEST_SEEDS)
        gain = improvement(best, best_reference)
        study.append([arm, number(best), "" if arm == REFERENCE else number(gain, 2, sign=True)])
        study_json.append({"method": arm, "reward": best, "improvement_over_imbalance_pct": gain})
        paired = estimate([improvement(a, b) for a, b in zip(final, reference, strict=True)])
        paired_tail = estimate(
            [improvement(a, b) for a, b in zip(last, reference_tail, strict=True)]
        )
        is_reference = arm == REFERENCE
        honest.append(
            [
                arm,
                interval(estimate(final)),
                "" if is_reference else interval(paired, 2, sign=True),
                interval(estimate(last)),
                "" if is_reference else interval(paired_tail, 2, sign=True),
            ]
        )
        honest_json.append(
            {
                "method": arm,
                "reward": estimate(final).as_dict(),
                "improvement_over_imbalance_pct": paired.as_dict(),
                f"reward_last_{tail}": estimate(last).as_dict(),
                f"improvement_over_imbalance_pct_last_{tail}": paired_tail.as_dict(),
            }
        )

    scenario = results.first(results.arms[0], "scenario")
    space = action_name("nearest", args.k)
    learners = [arm for arm in results.arms if results.first(arm, "kind") == "train"]
    others = [arm for arm in results.arms if arm not in learners]
    panels = {"the learners against imbalance": [REFERENCE, *learners], "the baselines": others}
    plot_learning_curves(
        results,
        panels,
        out / "learning_curves.png",
        title=f"exp2 on {scenario}: training weeks",
    )
    plot_component_costs(results, results.arms, out / "component_costs.png", tail=tail)
    summary = {
        "experiment": "exp2",
        "evaluation": headline_json,
        "scenario": scenario,
        "budget": {"weeks": args.weeks, "seeds": args.seeds, "k": args.k, "tail_weeks": tail},
        "improvement": "(a - b) / |b| * 100 of the weekly reward, b = imbalance; positive: "
        "a is better",
        "study_table": study_json,
        "honest_table": honest_json,
        "arms": {arm: arm_summary(results, arm, tail) for arm in results.arms},
    }
    write_json_atomic(out / "summary.json", summary)
    honest_header = [
        "method", f"week {week}", "improvement (%)", f"last {tail} weeks",
        f"improvement, last {tail} (%)",
    ]  # fmt: skip
    report = f"""# exp2: imbalance against the learners on "{space}", {scenario}

{args.seeds} seeds x {args.weeks} training weeks per run.

## Evaluation (the headline)

{headline}
## Training weeks

The sections below are the training weeks, under exploration (DQN) or sampled actions
(REINFORCE), as the study reported them. The baselines are simulated on exactly the weeks
(the same clients) that the learners train on. The weekly reward is the sum of the env's
hourly rewards over a week (higher is better). Improvement over imbalance is
(method - imbalance) / |imbalance| x 100.

### Training week {week}, the study's protocol (best of seeds 0 and 1)

{markdown_table(["method", f"week {week} reward", "improvement over imbalance (%)"], study)}

### Training week {week} and the last {tail} weeks, mean ± 95% interval over {args.seeds} seeds

Improvements are computed per seed (every method sees the same clients) and then averaged.

{markdown_table(honest_header, honest)}

### Every KPI, mean of the last {tail} training weeks and the seeds

{markdown_table(KPI_HEADER, kpi_rows(results, results.arms, tail))}

![training curves](learning_curves.png)

![component costs](component_costs.png)
"""
    return write_text_atomic(out / "report.md", report)
