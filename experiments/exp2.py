"""Experiment 2 of the study: imbalance relocation against the three learners on "4 nearest".

Recipe: train DQN, DDQN and REINFORCE on "4 nearest" and evaluate the baselines (imbalance,
the study's reference, plus LP rebalancing and stay) week by week on the very weeks the
learners train on; report the study's protocol (best of two seeds) and the mean and 95%
interval over all seeds, with each method's improvement over imbalance.

    savmarl experiment exp2 --out runs/exp2 [--seeds 5] [--weeks 100] [--workers 2]
    savmarl experiment exp2 --sharing centralised,shared --out runs/exp2   # zone agents too
"""

from __future__ import annotations

import dataclasses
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
from savmarl.experiments.decentral import label
from savmarl.policies import POLICIES, fixed_policies
from savmarl.policies.algorithms import ALGORITHM_NAMES, STUDY_ALGORITHMS, check_supported
from savmarl.validation import check_choice
from savmarl.vocabulary import SHARING

if TYPE_CHECKING:  # the report's modules and the runs load the envs: imported where used
    from savmarl.experiments.report import ReportSpec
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

    algorithms: tuple[str, ...] = field(
        default=STUDY_ALGORITHMS, metadata={"choices": ALGORITHM_NAMES}
    )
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
    sharing: tuple[str, ...] = field(default=("centralised",), metadata={"choices": SHARING})
    """How each learner covers the zones: the study's centralised planner by default; with
    shared (parameter-shared zone agents) or independent too, each learner trains once per
    variant, labelled "DQN, shared zone agents" and the like."""

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.seeds < BEST_SEEDS:
            raise ConfigError("seeds", self.seeds, f"at least {BEST_SEEDS} (the best of 2)")
        for algorithm in self.algorithms:
            check_choice("algorithms", algorithm, ALGORITHM_NAMES)
        if not self.sharing:
            raise ConfigError("sharing", self.sharing, f"one or more of {SHARING}")
        for sharing in self.sharing:
            check_choice("sharing", sharing, SHARING)
            for algorithm in self.algorithms:
                check_supported(algorithm, sharing=sharing)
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

    def learner(algorithm: str, sharing: str, seed: int) -> Arm:
        spec = RunSpec(
            "train", algorithm, sharing=sharing, env=args.learning_env(algorithm, k=args.k),
            seed=seed, weeks=args.weeks, scenario=args.scenario,
            learner=args.learner_settings(algorithm),
        )  # fmt: skip
        # the study's planner keeps the study's label; a zone-agent variant says which it is
        name = NAMES[algorithm] if sharing == "centralised" else label(algorithm, sharing)
        return Arm(name, spec)

    seeds = range(args.seeds)
    others = [p for p in args.baselines if p != REFERENCE]  # REFERENCE is its own label
    return (
        [baseline(REFERENCE, s) for s in seeds]
        + [learner(a, v, s) for a in args.algorithms for v in args.sharing for s in seeds]
        + [baseline(p, s) for p in others for s in seeds]
        + [
            baseline(p, s, weeks=0)
            for p in args.references
            for s in (seeds if POLICIES[p].draws else range(1))
        ]
    )


def main(args: Args) -> Path:
    """Run experiment 2 into ``args.out`` and return the path of its report."""
    from savmarl.experiments.flowmaps import report_maps
    from savmarl.experiments.report import write_report
    from savmarl.experiments.results import Evaluations, Results

    out = prepare(args)
    arms = build_arms(args)
    results = Results.read(run_arms(args, arms, "exp2"))
    maps = report_maps(Evaluations.read(out / "evaluation.csv"), arms, args.run_dir, out)
    spec = dataclasses.replace(report_spec(args, arms), figures=() if maps is None else (maps,))
    return write_report(spec, results, out)


def report_spec(args: Args, arms: list[Arm]) -> ReportSpec:
    """Every method against imbalance, on the training weeks; the planners of evaluation-only
    runs have no training weeks and are in the headline alone."""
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

    labels = list(dict.fromkeys(arm.label for arm in arms if arm.spec.weeks > 0))
    learners = list(dict.fromkeys(arm.label for arm in arms if arm.spec.kind == "train"))
    others = [label for label in labels if label not in learners]
    versus = "improvement_over_imbalance_pct"
    return ReportSpec(
        experiment="exp2",
        title=f'exp2: imbalance against the learners on "{action_name("nearest", args.k)}", '
        "{scenario}",
        comparisons=[Comparison(arm, REFERENCE, (arm,), {"method": arm}) for arm in labels],
        tables=[
            Table(
                "study_table",
                STUDY_PROTOCOL,
                ("method",),
                (
                    best("week {week} reward", "reward"),
                    best_gain("improvement over imbalance (%)", versus),
                ),
            ),
            Table(
                "honest_table",
                MEAN_OVER_SEEDS,
                ("method",),
                (
                    mean("week {week}", "reward"),
                    gain("improvement (%)", versus),
                    mean("last {tail} weeks", "reward_last_{tail}", tail=True),
                    gain("improvement, last {tail} (%)", versus + "_last_{tail}", tail=True),
                ),
                note="Improvements are computed per seed (every method sees the same clients) "
                "and then averaged.",
            ),
        ],
        panels={"the learners against imbalance": [REFERENCE, *learners], "the baselines": others},
        headline=(REFERENCE, BEST_BASELINE),
        intro="""\
The sections below are the training weeks, under exploration (DQN) or sampled actions
(REINFORCE), as the study reported them. The baselines are simulated on exactly the weeks
(the same clients) that the learners train on. The weekly reward is the sum of the env's
hourly rewards over a week (higher is better). Improvement over imbalance is
(method - imbalance) / |imbalance| x 100.""",
        improvement_over="imbalance",
        seeds=args.seeds,
        weeks=args.weeks,
        tail=min(TAIL_WEEKS, args.weeks),
        best_seeds=BEST_SEEDS,
        budget={"k": args.k, **args.env_budget()},
        env_note=args.env_note(),
    )
