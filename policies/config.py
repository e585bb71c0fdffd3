"""Typed, validated hyperparameters of the learners."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

from savmarl.errors import ConfigError
from savmarl.policies.algorithms import ALGORITHM_NAMES, check_supported
from savmarl.scenario import HOURS_PER_WEEK
from savmarl.validation import (
    MAX_SEED,
    MAX_STEPS,
    check_choice,
    check_flag,
    check_integer,
    check_memory,
    check_number,
)
from savmarl.vocabulary import NETWORKS, REINFORCE_BASELINES, SHARING


@dataclass(frozen=True)
class LearnerConfig:
    """Everything that defines a training run. Invalid values raise `ConfigError` at once.

    The study states the network (3n -> 120 -> 120 -> n x A, ReLU, softmax where sampling),
    the budget (100 weeks) and the 7-day episode; the other values are ours and documented in
    docs/learners.md.
    """

    algorithm: str = "dqn"
    """A registered algorithm (`savmarl.policies.algorithms.ALGORITHMS`): ``"dqn"``,
    ``"ddqn"`` (Double DQN), ``"reinforce"``, ``"ppo"``, ``"vdn"``, ``"a2c"`` or ``"sac"``."""
    sharing: str = "centralised"
    """``"centralised"`` (the study's planner), ``"shared"`` or ``"independent"`` per zone."""
    weeks: int = 100
    """Training episodes; each is ``episode_hours`` hourly steps."""
    episode_hours: int = HOURS_PER_WEEK
    seed: int = 0
    device: str = "cpu"
    """``"cpu"`` or ``"cuda"`` (an available GPU)."""
    hidden: tuple[int, ...] = (120, 120)
    gamma: float = 0.95
    """Discount per hour: a horizon of about a day."""
    learning_rate: float = 1e-3
    reward_scale: float = 1.0
    """Rewards are multiplied by this before learning (reported rewards are not)."""
    # DQN and Double DQN
    buffer_size: int = 50_000
    batch_size: int = 64
    learning_starts: int = 500
    """Steps of experience before the first update."""
    train_every: int = 1
    target_update_every: int = 500
    """Steps between copies of the online network into the target network."""
    target_tau: float = 0.0
    """DQN, Double DQN, VDN. 0: the target network is a copy of the online one, renewed every
    ``target_update_every`` steps. In (0, 1]: after every update the target moves this share
    of the way to the online network (Polyak averaging), and ``target_update_every`` is not
    used."""
    learning_rate_decay: float = 1.0
    """DQN, Double DQN, VDN: the learning rate at the run's last step as a share of
    ``learning_rate``, reached linearly from the first step (1: constant)."""
    epsilon_start: float = 1.0
    epsilon_end: float = 0.05
    epsilon_fraction: float = 0.3
    """Share of the training steps over which exploration decays linearly."""
    max_grad_norm: float = 10.0
    start_from_stay: bool = True
    """DQN, Double DQN, VDN: an output bias makes "stay" every zone's initial greedy action, so
    training starts from the strongest simple policy rather than from uniform relocation. PPO
    (``destination``, ``distribution``): each zone starts by staying with probability, or
    mean weight, 0.9."""
    # REINFORCE
    baseline: str = "hour"
    """What REINFORCE subtracts from the returns: ``"none"``, ``"hour"`` (a per-hour moving
    average) or ``"value"`` (a learned value of the state, trained on the returns)."""
    update_hours: int = 24
    """REINFORCE: one policy-gradient step per chunk of this many hours of each episode (24:
    seven a week; 168: one, the study's)."""
    episodes_per_batch: int = 1
    """REINFORCE: episodes gathered before their chunks are learnt from."""
    # evaluation
    eval_every: int = 10
    """Training weeks between greedy evaluations (and one after the last week)."""
    eval_weeks: int = 5
    """Evaluation weeks per evaluation, the same fixed weeks for every run (0: none)."""
    validation_weeks: int = 0
    """Validation weeks played at each evaluation, from a seed stream apart from the training
    and evaluation weeks (0: none). With any, the run reports the evaluation where the
    validation cost was lowest, and its checkpoint acts with that network: checkpoint
    selection by early stopping, blind to the evaluation weeks."""
    # PPO (savmarl.policies.ppo); docs/learners.md
    rollout_hours: int = HOURS_PER_WEEK
    """PPO: hourly steps per rollout; a rollout also ends with every episode."""
    ppo_epochs: int = 10
    """PPO: passes over each rollout."""
    minibatch_size: int = 42
    """PPO: steps per gradient step within a pass (4 minibatches of a week's rollout)."""
    clip_range: float = 0.2
    """PPO: the ratio's clipping range epsilon."""
    gae_lambda: float = 0.95
    """PPO: generalised advantage estimation's lambda."""
    entropy_coef: float = 0.01
    """PPO: weight of the policy's entropy bonus."""
    value_coef: float = 0.5
    """PPO: weight of the critic's squared error."""
    network: str = "mlp"
    """PPO: ``"mlp"`` (fully connected) or ``"graph"`` (message passing over the zone graph)."""
    graph_layers: int = 2
    """PPO with ``network="graph"``: graph convolutions, each ``hidden[0]`` wide."""
    graph_neighbours: int = 4
    """PPO with ``network="graph"``: a zone's edges go to its nearest zones by travel time."""
    simplex_head: str = "dirichlet"
    """PPO under ``distribution`` and ``rebalance``, and A2C: how a simplex (a zone's weights,
    the idle fleet's shares) is drawn: ``"dirichlet"`` (softplus concentrations) or
    ``"logistic_normal"`` (Gaussian logits through a softmax, one learnt spread)."""
    # SAC over Dirichlet desired distributions (savmarl.policies.sac); docs/learners.md
    tau: float = 0.005
    """SAC: the target critics' Polyak step per update, ``target <- (1 - tau) target + tau
    online`` (DQN's target network follows ``target_tau``, whose default is hard copies)."""
    initial_alpha: float = 0.1
    """SAC: the entropy temperature alpha at the start (all along with ``learn_alpha=false``)."""
    learn_alpha: bool = True
    """SAC: tune alpha against ``target_entropy`` (automatic entropy tuning)."""
    target_entropy: float = -1.0
    """SAC: the Dirichlet's target entropy per dimension of the simplex (n - 1 for n zones),
    below the uniform Dirichlet's (the most there is, so at most 0)."""
    critic_learning_rate: float = 1e-3
    """SAC: the twin critics' step size (``learning_rate`` is the actor's and alpha's)."""

    def __post_init__(self) -> None:
        check_choice("algorithm", self.algorithm, ALGORITHM_NAMES)
        check_choice("sharing", self.sharing, SHARING)
        if self.device not in ("cpu", "cuda") and not str(self.device).startswith("cuda:"):
            raise ConfigError("device", self.device, "'cpu' or 'cuda'")
        # every count within what numpy and torch take and the memory budget allows, so a
        # value from a flag, --set, a TOML file or a checkpoint fails here, not in an allocation
        for name, low, high in LIMITS:
            check_integer(name, getattr(self, name), low, high)
        if not isinstance(self.hidden, tuple) or not self.hidden:
            raise ConfigError("hidden", self.hidden, "a non-empty tuple of layer sizes")
        for size in self.hidden:
            check_integer("hidden", size, 1, MAX_WIDTH)
        # the hidden layers alone, before the scenario's sizes are known (`check_network_size`
        # adds the input and output layers); float32 weights, a target copy and Adam's two
        check_memory(
            "hidden",
            self.hidden,
            16.0 * sum(a * b for a, b in zip(self.hidden, self.hidden[1:], strict=False)),
            "network",
        )
        check_memory("buffer_size", self.buffer_size, 16.0 * self.buffer_size, "replay buffer")
        check_number("gamma", self.gamma, 0.0, 1.0)
        check_number("learning_rate", self.learning_rate, 0.0, open_low=True)
        check_number("reward_scale", self.reward_scale, 0.0, open_low=True)
        check_number("epsilon_start", self.epsilon_start, 0.0, 1.0)
        check_number("epsilon_end", self.epsilon_end, 0.0, 1.0)
        check_number("epsilon_fraction", self.epsilon_fraction, 0.0, 1.0)
        check_number("max_grad_norm", self.max_grad_norm, 0.0, open_low=True)
        check_number("target_tau", self.target_tau, 0.0, 1.0)
        check_number("learning_rate_decay", self.learning_rate_decay, 0.0, 1.0, open_low=True)
        check_flag("start_from_stay", self.start_from_stay)
        check_choice("baseline", self.baseline, REINFORCE_BASELINES)
        self._check_beyond_the_study()
        self._check_soft_actor_critic()

    def _check_beyond_the_study(self) -> None:
        """The fields of PPO, its graph network and VDN."""
        check_number("clip_range", self.clip_range, 0.0, open_low=True)
        check_number("gae_lambda", self.gae_lambda, 0.0, 1.0)
        check_number("entropy_coef", self.entropy_coef, 0.0)
        check_number("value_coef", self.value_coef, 0.0, open_low=True)
        check_choice("network", self.network, NETWORKS)
        check_choice("simplex_head", self.simplex_head, SIMPLEX_HEADS)
        check_supported(self.algorithm, network=self.network)
        if self.network == "graph":
            if self.sharing == "independent":
                raise ConfigError(
                    "sharing", self.sharing, "'centralised' or 'shared' with network='graph' "
                    "(one set of weights for every zone)",
                )  # fmt: skip

    def _check_soft_actor_critic(self) -> None:
        """The fields of SAC."""
        check_number("tau", self.tau, 0.0, 1.0, open_low=True)
        check_number("initial_alpha", self.initial_alpha, 0.0, open_low=True)
        check_flag("learn_alpha", self.learn_alpha)
        check_number("target_entropy", self.target_entropy, high=0.0)
        check_number("critic_learning_rate", self.critic_learning_rate, 0.0, open_low=True)

    def as_dict(self) -> dict[str, Any]:
        """A JSON-ready copy. A field of `ADDED_LATER` appears only where it differs from its
        default, so the runs and checkpoints made before it came keep their ids and resume."""
        values = dataclasses.asdict(self)
        values["hidden"] = list(self.hidden)
        for name, default in ADDED_LATER.items():
            if values[name] == default:
                del values[name]
        return values

    @classmethod
    def from_dict(cls, values: dict[str, Any]) -> LearnerConfig:
        """The inverse of `as_dict`; unknown keys are an error."""
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(values) - known)
        if unknown:
            raise ConfigError("config", unknown, f"only the keys {sorted(known)}")
        values = dict(values)
        if isinstance(values.get("baseline"), bool):  # checkpoints from before the choices
            values["baseline"] = "hour" if values["baseline"] else "none"
        if "hidden" in values and isinstance(values["hidden"], list):
            values["hidden"] = tuple(values["hidden"])
        return cls(**values)


SIMPLEX_HEADS = ("dirichlet", "logistic_normal")
"""PPO's and A2C's heads for the decisions whose action is a simplex
(`LearnerConfig.simplex_head`)."""

MAX_WEEKS = 10_000
"""Training, evaluation and validation weeks at most (as ``--weeks``): a run keeps every week's
record, and every evaluation week's demand is drawn up front."""
MAX_WIDTH = 65_536
"""A hidden layer's width at most; `check_network_size` bounds the whole network."""
LIMITS = (
    ("weeks", 1, MAX_WEEKS),
    ("episode_hours", 1, HOURS_PER_WEEK * MAX_WEEKS),
    ("seed", 0, MAX_SEED),
    ("buffer_size", 1, MAX_STEPS),
    ("batch_size", 1, 10**6),
    ("learning_starts", 0, MAX_STEPS),
    ("train_every", 1, MAX_STEPS),
    ("target_update_every", 1, MAX_STEPS),
    ("eval_every", 1, MAX_WEEKS),
    ("eval_weeks", 0, MAX_WEEKS),
    ("validation_weeks", 0, MAX_WEEKS),
    ("update_hours", 1, HOURS_PER_WEEK * MAX_WEEKS),
    ("episodes_per_batch", 1, MAX_WEEKS),
    ("rollout_hours", 1, HOURS_PER_WEEK * MAX_WEEKS),
    ("ppo_epochs", 1, 10_000),
    ("minibatch_size", 1, 10**6),
    ("graph_layers", 1, 100),
    ("graph_neighbours", 1, 500),
)
"""Each integer field's range (low, high): within int64 and the memory budget (see
docs/reliability.md)."""


def check_network_size(
    config: LearnerConfig, inputs: int, outputs: int, copies: int = 1, *, error=ConfigError
) -> None:
    """Refuse ``copies`` networks of ``inputs`` -> ``config.hidden`` -> ``outputs`` whose
    float32 weights, target copy and Adam moments exceed the memory budget, before any is
    built."""
    widths = (inputs, *config.hidden, outputs)
    weights = copies * sum(a * b + b for a, b in zip(widths, widths[1:], strict=False))
    check_memory("hidden", config.hidden, 16.0 * weights, "network", error=error)


ADDED_LATER = {
    "validation_weeks": 0,
    "simplex_head": "dirichlet",
    **{"tau": 0.005, "initial_alpha": 0.1, "learn_alpha": True, "target_entropy": -1.0},
    "critic_learning_rate": 1e-3,
    "target_tau": 0.0,
    "learning_rate_decay": 1.0,
}
"""Fields that came after runs were stored, with their defaults: `LearnerConfig.as_dict`
leaves them out at their default, as every run made before them had it."""
