"""PPO: a clipped actor-critic over per-zone heads, for the three decisions of the envs.

The learner collects a rollout of ``rollout_hours`` steps (cut at every episode's end, so a
checkpoint never holds half a rollout), estimates advantages by GAE against its critic, and
takes ``ppo_epochs`` passes of minibatch steps on the clipped surrogate, the critic's squared
error and an entropy bonus (Schulman et al. 2017). The actor has one head per zone:

* ``decision="destination"``: a categorical over the zone's allowed choices (masked logits).
* ``decision="distribution"``: a Dirichlet over the zone's allowed choices, whose sample is the
  weights the zone's freed vehicles draw their destinations from.
* ``decision="rebalance"``: one Dirichlet concentration per zone. Each zone draws its own
  Gamma(concentration) amount; normalised over the zones these are a Dirichlet sample, the
  desired distribution of the idle fleet (after Gammelli et al. 2021). The learner hands the
  env the normalised shares.

Under ``simplex_head="logistic_normal"`` the two simplex decisions draw from a logistic normal
instead: each allowed entry's output is the mean of a Gaussian logit, every logit has the same
learnt standard deviation (one state-independent parameter, as PPO's Gaussian policies have),
and the drawn logits go through a softmax over the group's allowed entries. The policy's mode
is the softmax of the means. A Dirichlet's mean nears a corner only as its small
concentration nears the floor, where the softplus is flat, or as its large one grows, which
narrows it too: its mean and its spread are tied. The logistic normal's mode moves with its
logits' differences, and its spread apart.

Zones draw independently given the state, so the joint log-probability of an hour is the sum
over zones (over zone groups for the Dirichlet). The critic is one value of the global state
(a centralised critic: all zones share the hour's reward). ``sharing`` picks the actor's
weights as for the other learners: one planner network, one network shared by the zones (the
zone's one-hot is an input: MAPPO-style parameter sharing), or one per zone. ``network="graph"``
replaces actor and critic by `savmarl.policies.graph.GraphActorCritic`.

The surrogate, GAE and the distributions' densities are plain functions, checked by hand.
"""

from __future__ import annotations

import numpy as np
import torch
from torch import nn

from savmarl.envs.decisions import decision_mode
from savmarl.errors import ConfigError
from savmarl.policies.config import LearnerConfig
from savmarl.policies.learning import TorchLearner
from savmarl.policies.networks import _mlp, _ZoneLinear, masked
from savmarl.scenario import Scenario
from savmarl.vocabulary import DECISIONS

MIN_CONCENTRATION = 0.1
"""The Dirichlet's concentrations are softplus(output) + this: smaller ones draw shares that
underflow to 0 in float64."""


INITIAL_CONCENTRATION = 2.0
"""Every Dirichlet concentration of an untrained actor: draws close to the uniform shares,
yet spread enough to explore."""


STAY_SHARE = 0.9
"""Under ``start_from_stay``, the probability (``destination``) or the mean weight
(``distribution``) an untrained zone puts on staying."""


INITIAL_SPREAD = 1.0
"""The logistic normal's initial standard deviation of every logit: an untrained zone's
weights (two choices) are the logistic of N(0, 2), spread over most of the simplex."""


def _inverse_softplus(concentration: float) -> float:
    """The output whose `concentrations` is ``concentration``."""
    return float(np.log(np.expm1(concentration - MIN_CONCENTRATION)))


# ---------------------------------------------------------------- advantages and losses
def gae(
    rewards: np.ndarray,
    values: np.ndarray,
    next_values: np.ndarray,
    episode_ends: np.ndarray,
    gamma: float,
    lam: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Generalised advantage estimates and the critic's targets (returns) of a rollout.

    ``next_values[t]`` is V of the state after step t. Episodes end only by time limit, so
    every step bootstraps from it; ``episode_ends[t]`` (the last step of an episode) only stops
    the advantages of one episode from flowing into the one before.
    """
    deltas = rewards + gamma * next_values - values
    advantages = np.zeros(len(rewards))
    running = 0.0
    for t in range(len(rewards) - 1, -1, -1):
        running = deltas[t] + (0.0 if episode_ends[t] else gamma * lam * running)
        advantages[t] = running
    return advantages, advantages + values


def clipped_surrogate(
    log_probs: torch.Tensor, old_log_probs: torch.Tensor, advantages: torch.Tensor, clip: float
) -> torch.Tensor:
    """PPO's policy loss: ``-mean(min(rho A, clip(rho, 1 - clip, 1 + clip) A))``."""
    ratio = torch.exp(log_probs - old_log_probs)
    clipped = torch.clamp(ratio, 1.0 - clip, 1.0 + clip)
    return -torch.min(ratio * advantages, clipped * advantages).mean()


# ---------------------------------------------------------------- distributions
def categorical_log_prob(
    logits: torch.Tensor, masks: torch.Tensor, actions: torch.Tensor
) -> torch.Tensor:
    """(B,) joint log-probability of per-zone actions (B, n) under masked logits (B, n, A)."""
    log_probs = torch.log_softmax(masked(logits, masks), dim=2)
    return log_probs.gather(2, actions.unsqueeze(2)).squeeze(2).sum(dim=1)


def categorical_entropy(logits: torch.Tensor, masks: torch.Tensor) -> torch.Tensor:
    """(B,) the sum over zones of each zone's entropy over its allowed actions."""
    log_probs = torch.log_softmax(masked(logits, masks), dim=2)
    # masked entries are -inf: zeroed before the product, which would be nan in the gradient
    safe = log_probs.masked_fill(masks == 0, 0.0)
    return -(safe.exp() * safe).masked_fill(masks == 0, 0.0).sum(dim=(1, 2))


def concentrations(outputs: torch.Tensor) -> torch.Tensor:
    """Dirichlet concentrations (float64) from a network's outputs."""
    return torch.nn.functional.softplus(outputs.double()) + MIN_CONCENTRATION


def dirichlet_log_prob(
    alpha: torch.Tensor, masks: torch.Tensor, weights: torch.Tensor
) -> torch.Tensor:
    """(B,) the summed log-densities of G Dirichlets (B, G, K) over their allowed entries.

    ``log p(w) = lgamma(sum a) - sum lgamma(a) + sum (a - 1) log w``, every sum over the
    group's allowed entries. A group with one allowed entry has density 1 (log 0).
    """
    allowed = masks == 1
    zero = torch.zeros_like(alpha)
    a = torch.where(allowed, alpha, zero)
    logs = torch.log(torch.clamp(weights.double(), min=1e-300))
    total = a.sum(dim=2)
    per_group = (
        torch.lgamma(total)
        - torch.where(allowed, torch.lgamma(alpha), zero).sum(dim=2)
        + torch.where(allowed, (alpha - 1.0) * logs, zero).sum(dim=2)
    )
    return per_group.sum(dim=1)


def dirichlet_entropy(alpha: torch.Tensor, masks: torch.Tensor) -> torch.Tensor:
    """(B,) the summed differential entropies of G Dirichlets (B, G, K) over allowed entries.

    ``H = sum lgamma(a) - lgamma(a0) + (a0 - K) digamma(a0) - sum (a - 1) digamma(a)``.
    """
    allowed = masks == 1
    zero = torch.zeros_like(alpha)
    total = torch.where(allowed, alpha, zero).sum(dim=2)
    count = allowed.sum(dim=2).double()
    per_group = (
        torch.where(allowed, torch.lgamma(alpha), zero).sum(dim=2)
        - torch.lgamma(total)
        + (total - count) * torch.digamma(total)
        - torch.where(allowed, (alpha - 1.0) * torch.digamma(alpha), zero).sum(dim=2)
    )
    return per_group.sum(dim=1)


def sample_dirichlet(alpha: np.ndarray, masks: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """(G, K) weights: Gamma(alpha) draws on allowed entries, normalised per group."""
    draws = np.where(masks == 1, rng.gamma(alpha), 0.0)
    totals = draws.sum(axis=1, keepdims=True)
    # a group whose draws all underflow (not seen at the concentrations floor) takes its mean
    means = np.where(masks == 1, alpha, 0.0)
    means = means / means.sum(axis=1, keepdims=True)
    return np.where(totals > 0, draws / np.where(totals > 0, totals, 1.0), means)


def _centred_log_ratios(
    means: torch.Tensor, masks: torch.Tensor, weights: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """``log w - mean`` less its mean over each group's allowed entries (0 elsewhere), and
    each group's count of allowed entries, K (float64)."""
    allowed = masks == 1
    zero = torch.zeros_like(means, dtype=torch.float64)
    logs = torch.log(torch.clamp(weights.double(), min=1e-300))
    residual = torch.where(allowed, logs - means.double(), zero)
    count = allowed.sum(dim=2).double()
    centre = residual.sum(dim=2, keepdim=True) / torch.clamp(count, min=1.0).unsqueeze(2)
    return torch.where(allowed, residual - centre, zero), count


def logistic_normal_log_prob(
    means: torch.Tensor, log_std: torch.Tensor, masks: torch.Tensor, weights: torch.Tensor
) -> torch.Tensor:
    """(B,) the summed log-densities of G logistic normals (B, G, K) over allowed entries.

    The weights are ``softmax(z)`` over a group's K allowed entries, with independent logits
    ``z ~ N(means, std^2)``; the density is that of their additive log-ratios
    ``y_i = log(w_i / w_K)``, a Gaussian of mean ``means_i - means_K`` and covariance
    ``std^2 (I + 1 1^T)`` (Aitchison's logistic normal, less its Jacobian ``1 / prod w``,
    which no parameter moves and which cancels in PPO's ratio). Its quadratic form is the
    sum of the squared centred log-ratios over ``std^2``, whichever entry is the reference.
    A group with one allowed entry has density 1 (log 0).
    """
    centred, count = _centred_log_ratios(means, masks, weights)
    log_std = log_std.double()
    per_group = -0.5 * (
        centred.square().sum(dim=2) * torch.exp(-2.0 * log_std)
        + (count - 1.0) * (2.0 * log_std + np.log(2.0 * np.pi))
        + torch.log(torch.clamp(count, min=1.0))
    )
    return per_group.sum(dim=1)


def logistic_normal_entropy(log_std: torch.Tensor, masks: torch.Tensor) -> torch.Tensor:
    """(B,) the summed entropies of G logistic normals' log-ratios (B, G, K), allowed entries
    only: ``0.5 log det(2 pi e std^2 (I + 1 1^T))`` per group of K, which is
    ``(K - 1)(0.5 log(2 pi e) + log std) + 0.5 log K``."""
    count = (masks == 1).sum(dim=2).double()
    log_std = log_std.double()
    per_group = (count - 1.0) * (0.5 * np.log(2.0 * np.pi * np.e) + log_std) + 0.5 * torch.log(
        torch.clamp(count, min=1.0)
    )
    return per_group.sum(dim=1)


def masked_softmax(logits: np.ndarray, masks: np.ndarray) -> np.ndarray:
    """(G, K) the softmax of each group's logits over its allowed entries (0 elsewhere)."""
    allowed = masks == 1
    top = np.where(allowed, logits, -np.inf).max(axis=1, keepdims=True)
    exponents = np.where(allowed, np.exp(np.where(allowed, logits - top, 0.0)), 0.0)
    return exponents / exponents.sum(axis=1, keepdims=True)


def sample_logistic_normal(
    means: np.ndarray, std: float, masks: np.ndarray, rng: np.random.Generator
) -> np.ndarray:
    """(G, K) weights: the softmax over each group's allowed entries of ``means + std * N(0, 1)``
    (a draw for every entry, allowed or not, so the generator moves the same at any mask)."""
    return masked_softmax(means + std * rng.standard_normal(means.shape), masks)


# ---------------------------------------------------------------- networks
class ActorCritic(nn.Module):
    """Per-zone outputs (B, n, width) and values (B,) from global states (B, S), fully connected.

    The actor shares its weights as ``sharing`` says (see `savmarl.policies.networks`); the
    critic is one network of the global state.
    """

    def __init__(
        self, n_zones: int, state_dim: int, width: int, sharing: str, hidden: tuple[int, ...]
    ) -> None:
        super().__init__()
        self.n_zones, self.width, self.sharing = n_zones, width, sharing
        n = n_zones
        if sharing == "centralised":
            self.actor = _mlp((state_dim, *hidden, n * width))
        elif sharing == "shared":
            self.actor = _mlp((state_dim + n, *hidden, width))
            self.register_buffer("identity", torch.eye(n))
        else:
            sizes = (state_dim, *hidden, width)
            layers: list[nn.Module] = []
            for i, (fan_in, fan_out) in enumerate(zip(sizes[:-1], sizes[1:], strict=True)):
                layers.append(_ZoneLinear(n, fan_in, fan_out))
                if i < len(sizes) - 2:
                    layers.append(nn.ReLU())
            self.actor = nn.Sequential(*layers)
        self.critic = _mlp((state_dim, *hidden, 1))

    def forward(self, states: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        return self.policy_outputs(states), self.critic(states).squeeze(1)

    def policy_outputs(self, states: torch.Tensor) -> torch.Tensor:
        """The actor's (B, n, width) alone: acting needs no value."""
        batch, n = states.shape[0], self.n_zones
        if self.sharing == "centralised":
            return self.actor(states).view(batch, n, self.width)
        per_zone = states.unsqueeze(1).expand(batch, n, states.shape[1])
        if self.sharing == "shared":
            identity = self.identity.unsqueeze(0).expand(batch, n, n)
            per_zone = torch.cat([per_zone, identity], dim=2)
        return self.actor(per_zone)

    def output_layers(self) -> list[nn.Module]:
        """The actor's last layer (scaled down at initialisation)."""
        return [m for m in self.actor if isinstance(m, nn.Linear | _ZoneLinear)][-1:]


# ---------------------------------------------------------------- the learner
class PPOLearner(TorchLearner):
    """PPO for one of the env's decisions (the `savmarl.policies.learning.Learner` interface).

    ``act`` and ``greedy`` return the action as the env takes it: (n,) indices for
    ``"destination"``, (n, A) weights for ``"distribution"``, (n,) shares for ``"rebalance"``.
    """

    fused_adam = False
    """torch's per-tensor Adam, as PPO has always had: the fused kernel moves the loss in its
    last bits, so the shipped tuned PPO's results would change with it."""
    checked_sizes = ("state_dim", "decision")

    def __init__(
        self,
        n_zones: int,
        n_actions: int,
        config: LearnerConfig,
        *,
        state_dim: int,
        decision: str = "destination",
        adjacency: np.ndarray | None = None,
        stay: np.ndarray | None = None,
    ) -> None:
        """``stay``: each zone's "stay" action index (default 0, a nearest-zones table's),
        favoured at the start under ``config.start_from_stay``."""
        if decision not in DECISIONS:
            raise ConfigError("decision", decision, f"one of {DECISIONS}")
        if config.network == "graph" and adjacency is None:
            raise ConfigError("network", "graph", "a zone adjacency (make_learner builds it)")
        super().__init__(n_zones, n_actions, config, state_dim)
        self._entropy: torch.Tensor | None = None
        self.decision = decision
        self.mode = decision_mode(decision)
        """The decision's object: the form of the actor's outputs and of the action."""
        self.logistic = config.simplex_head == "logistic_normal"
        """Whether the simplex decisions draw from a logistic normal, not a Dirichlet."""
        if self.logistic and self.mode.discrete:
            raise ConfigError(
                "simplex_head", config.simplex_head,
                f"'dirichlet' under the decision {decision!r}, whose head is a categorical",
            )  # fmt: skip
        width = self.mode.zone_width(n_actions)
        if config.network == "graph":
            from savmarl.policies.graph import GraphActorCritic

            network = self.seeded(
                lambda: GraphActorCritic(
                    n_zones, self.state_dim, width, adjacency, config.hidden, config.graph_layers
                )
            )
        else:
            network = self.seeded(
                lambda: ActorCritic(n_zones, self.state_dim, width, config.sharing, config.hidden)
            )
        # a small last actor layer starts every zone near its uniform policy; a Dirichlet
        # starts at concentrations of INITIAL_CONCENTRATION
        dirichlet = not self.mode.discrete and not self.logistic
        start = _inverse_softplus(INITIAL_CONCENTRATION) if dirichlet else 0.0
        with torch.no_grad():
            for layer in network.output_layers():
                layer.weight.mul_(0.01)
                layer.bias.fill_(start)
        if self.logistic:
            # one spread for every logit of every zone, learnt as an actor weight (its name
            # is not the critic's); the Dirichlet's networks keep the keys they always had
            network.register_parameter(
                "log_std", nn.Parameter(torch.tensor(float(np.log(INITIAL_SPREAD))))
            )
        self.set_network(network)
        stay = np.zeros(n_zones, np.int64) if stay is None else np.asarray(stay, np.int64)
        self.stay_offset = self._tensor(self._initial_offset(width, stay))
        """(n, width) added to the actor's outputs: a fixed prior, learnt around like a bias."""
        self.actor_parameters = [
            p for name, p in self.network.named_parameters() if not name.startswith("critic")
        ]
        self.critic_parameters = [
            p for name, p in self.network.named_parameters() if name.startswith("critic")
        ]
        # the running rollout; rollouts end with episodes, where checkpoints are taken, so it
        # is never part of a checkpoint
        self._rollout: list[tuple[np.ndarray, np.ndarray, np.ndarray, float, np.ndarray, bool]]
        self._rollout = []

    @classmethod
    def build(
        cls, n_zones: int, n_actions: int, config: LearnerConfig, *, state_dim: int | None,
        stay: np.ndarray | None, decision: str, scenario: Scenario | None,
    ) -> PPOLearner:  # fmt: skip
        """A PPO learner for an env of these sizes, its graph network over ``scenario``'s
        zones (`savmarl.policies.factory.make_learner`)."""
        if state_dim is None:
            raise ConfigError("state_dim", None, "the length of the env's state, for PPO")
        adjacency = None
        if config.network == "graph":
            from savmarl.policies.graph import zone_adjacency

            if scenario is None:
                raise ConfigError("scenario", None, "the scenario whose zone graph PPO runs on")
            adjacency = zone_adjacency(scenario, config.graph_neighbours)
        return cls(
            n_zones, n_actions, config, state_dim=state_dim, decision=decision,
            adjacency=adjacency, stay=stay,
        )  # fmt: skip

    def _initial_offset(self, width: int, stay: np.ndarray) -> np.ndarray:
        """Under ``start_from_stay``, what makes each zone start by mostly staying, as the
        DQNs start from "stay": a logit margin giving "stay" `STAY_SHARE` of the
        probability, or concentrations whose mean puts `STAY_SHARE` of the weight on it
        (the sum of the concentrations kept). A decision without a stay action (``rebalance``):
        zeros."""
        offset = np.zeros((self.n_zones, width), np.float32)
        if not self.config.start_from_stay or not self.mode.has_stay or width < 2:
            return offset
        zones = np.arange(self.n_zones)
        if self.mode.discrete or self.logistic:  # logits: the softmax's margin for "stay"
            offset[zones, stay] = np.log(STAY_SHARE * (width - 1) / (1.0 - STAY_SHARE))
            return offset
        total = INITIAL_CONCENTRATION * width
        others = (1.0 - STAY_SHARE) * total / (width - 1)
        offset[:] = _inverse_softplus(others) - _inverse_softplus(INITIAL_CONCENTRATION)
        offset[zones, stay] = _inverse_softplus(STAY_SHARE * total) - _inverse_softplus(
            INITIAL_CONCENTRATION
        )
        return offset

    # --- acting
    def _outputs(self, state: np.ndarray) -> torch.Tensor:
        with torch.no_grad():
            return self.network.policy_outputs(self._tensor(state[None]))[0] + self.stay_offset

    def _groups(self, masks: np.ndarray) -> np.ndarray:
        """The Dirichlet groups' masks: each zone's choices, or (rebalance) one over zones."""
        if self.mode.simplex_over_zones:
            return np.ones((*masks.shape[:-2], 1, self.n_zones), np.int8)
        return masks

    def act(self, state: np.ndarray, mask: np.ndarray) -> np.ndarray:
        """Sample each zone's action from the policy, with the learner's generator."""
        outputs = self._outputs(state)
        if self.mode.discrete:
            logits = masked(outputs, self._tensor(mask, torch.int8))
            probabilities = torch.softmax(logits.double(), dim=1).cpu().numpy()
            cumulative = probabilities.cumsum(axis=1)
            draws = self.rng.random((self.n_zones, 1)) * cumulative[:, -1:]
            chosen = (draws < cumulative).argmax(axis=1)
            return np.where(mask[np.arange(self.n_zones), chosen] == 1, chosen, mask.argmax(1))
        groups = self._groups(mask)
        if self.logistic:
            means = outputs.double().cpu().numpy().reshape(groups.shape)
            std = float(torch.exp(self.network.log_std.detach().double()))
            weights = sample_logistic_normal(means, std, groups, self.rng)
        else:
            alpha = concentrations(outputs).cpu().numpy().reshape(groups.shape)
            weights = sample_dirichlet(alpha, groups, self.rng)
        return weights.reshape(-1) if self.mode.simplex_over_zones else weights

    def greedy(self, state: np.ndarray, mask: np.ndarray) -> np.ndarray:
        """The mode of each zone's categorical, each Dirichlet's mean, or each logistic
        normal's mode (the softmax of its means)."""
        outputs = self._outputs(state)
        if self.mode.discrete:
            return masked(outputs, self._tensor(mask, torch.int8)).argmax(dim=1).cpu().numpy()
        groups = self._groups(mask)
        if self.logistic:
            weights = masked_softmax(outputs.double().cpu().numpy().reshape(groups.shape), groups)
            return weights.reshape(-1) if self.mode.simplex_over_zones else weights
        alpha = concentrations(outputs).cpu().numpy().reshape(groups.shape)
        alpha = np.where(groups == 1, alpha, 0.0)
        weights = alpha / alpha.sum(axis=1, keepdims=True)
        return weights.reshape(-1) if self.mode.simplex_over_zones else weights

    # --- learning
    def observe(
        self,
        state: np.ndarray,
        mask: np.ndarray,
        actions: np.ndarray,
        reward: float,
        next_state: np.ndarray,
        next_mask: np.ndarray,
        episode_over: bool,
    ) -> None:
        """Remember the step; update at a rollout's or an episode's end."""
        scaled = reward * self.config.reward_scale
        self._rollout.append((state, mask, np.asarray(actions), scaled, next_state, episode_over))
        self.steps += 1
        if episode_over or len(self._rollout) >= self.config.rollout_hours:
            self._update()
            self._rollout = []

    def _evaluate(
        self, states: torch.Tensor, masks: torch.Tensor, actions: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Log-probabilities (B,), entropies (B,) and values (B,) of a batch."""
        outputs, values = self.network(states)
        outputs = outputs + self.stay_offset
        if self.mode.discrete:
            log_probs = categorical_log_prob(outputs, masks, actions)
            return log_probs, categorical_entropy(outputs, masks), values
        if self.logistic:
            means, log_std = outputs.reshape(masks.shape), self.network.log_std
            log_probs = logistic_normal_log_prob(means, log_std, masks, actions)
            return log_probs, logistic_normal_entropy(log_std, masks), values
        alpha = concentrations(outputs).reshape(masks.shape)
        return dirichlet_log_prob(alpha, masks, actions), dirichlet_entropy(alpha, masks), values

    def _update(self) -> None:
        c = self.config
        states, masks, actions, rewards, next_states, ends = zip(*self._rollout, strict=True)
        states = self._tensor(np.stack(states))
        masks_array = np.stack(masks)
        if self.mode.discrete:
            masks_t = self._tensor(masks_array, torch.int8)
            actions_t = self._tensor(np.stack(actions), torch.int64)
        else:
            groups = self._groups(masks_array)
            masks_t = self._tensor(groups, torch.int8)
            actions_t = self._tensor(np.stack(actions).reshape(groups.shape), torch.float64)
        with torch.no_grad():
            old_log_probs, _, values = self._evaluate(states, masks_t, actions_t)
            _, next_values = self.network(self._tensor(np.stack(next_states)))
        advantages, returns = gae(
            np.array(rewards), values.double().cpu().numpy(),
            next_values.double().cpu().numpy(), np.array(ends), c.gamma, c.gae_lambda,
        )  # fmt: skip
        advantages_t = self._tensor(advantages, torch.float64)
        returns_t = self._tensor(returns)
        size = len(rewards)
        for _ in range(c.ppo_epochs):
            order = self.rng.permutation(size)
            for start in range(0, size, c.minibatch_size):
                index = torch.as_tensor(order[start : start + c.minibatch_size])
                log_probs, entropy, value = self._evaluate(
                    states[index], masks_t[index], actions_t[index]
                )
                batch = advantages_t[index]
                if len(index) > 1:
                    batch = (batch - batch.mean()) / (batch.std() + 1e-8)
                policy_loss = clipped_surrogate(
                    log_probs, old_log_probs[index], batch, c.clip_range
                )
                value_loss = ((value - returns_t[index]) ** 2).mean()
                mean_entropy = entropy.mean().float()
                loss = (
                    policy_loss.float()
                    + c.value_coef * value_loss
                    - (c.entropy_coef * mean_entropy)
                )
                self._entropy = mean_entropy.detach()  # for the training log only
                # actor and critic clipped apart: the critic's errors (values of about -100)
                # must not shrink the actor's steps
                self.step_optimizer(loss, (self.actor_parameters, self.critic_parameters))

    @property
    def last_entropy(self) -> float:
        """The last minibatch's mean policy entropy (nan before the first update)."""
        return float("nan") if self._entropy is None else float(self._entropy)
