"""A2C: advantage actor-critic over the idle fleet's desired Dirichlet, on graph networks.

The on-policy learner of Gammelli et al. (2021): the actor
(`savmarl.policies.graph_rl.GraphActor`) gives one Dirichlet concentration per zone, the
desired distribution of the idle fleet that the env's ``rebalance`` decision carries out, and
a graph critic V(s) (`savmarl.policies.graph_rl.GraphCritic`, pooled over the zones) gives the
baseline. The learner collects ``rollout_hours`` steps (cut at every episode's end, so a
checkpoint never holds half a rollout), estimates advantages by GAE (``gae_lambda``; 1 gives
the n-step returns of the rollout, `savmarl.policies.ppo.gae`) and takes one gradient step on

    ``-mean(log pi(a | s) A) + value_coef mean((V(s) - R)^2) - entropy_coef mean(H[pi(s)])``

with the advantages A standardised over the rollout (the step's size then does not follow
the reward's scale). Actor and critic share the optimiser; their gradients are clipped apart.

Under ``simplex_head="logistic_normal"`` the desired shares are drawn as PPO's are under it
(`savmarl.policies.ppo`): the softmax over the zones of Gaussian logits, the actor's outputs
their means and one learnt spread for all; the greedy policy is the softmax of the means. A
Dirichlet ties its mean and its spread, so a policy gradient that moves the mean narrows it
too; the logistic normal moves them apart.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch

from savmarl.policies.config import LearnerConfig
from savmarl.policies.graph_rl import GraphCritic, GraphDirichletLearner
from savmarl.policies.learning import make_adam
from savmarl.policies.ppo import (
    INITIAL_SPREAD,
    dirichlet_entropy,
    dirichlet_log_prob,
    gae,
    logistic_normal_entropy,
    logistic_normal_log_prob,
    masked_softmax,
    sample_logistic_normal,
)


def a2c_loss(
    log_probs: torch.Tensor,
    entropies: torch.Tensor,
    values: torch.Tensor,
    advantages: torch.Tensor,
    returns: torch.Tensor,
    value_coef: float,
    entropy_coef: float,
) -> torch.Tensor:
    """``-mean(log_probs A) + value_coef mean((values - returns)^2) - entropy_coef
    mean(entropies)``, A the advantages standardised (when there are two or more)."""
    if len(advantages) > 1:
        advantages = (advantages - advantages.mean()) / (advantages.std() + 1e-8)
    policy = -(log_probs * advantages.detach()).mean()
    value = ((values - returns) ** 2).mean()
    return policy + value_coef * value - entropy_coef * entropies.mean()


class A2CLearner(GraphDirichletLearner):
    """A2C for the ``rebalance`` decision (the `savmarl.policies.learning.Learner`
    interface); see the module docstring."""

    def __init__(
        self,
        n_zones: int,
        n_actions: int,
        config: LearnerConfig,
        *,
        state_dim: int,
        graph: tuple[np.ndarray, np.ndarray, np.ndarray],
        decision: str,
    ) -> None:
        super().__init__(
            n_zones, n_actions, config, state_dim=state_dim, graph=graph, decision=decision
        )
        c = config
        self.logistic = c.simplex_head == "logistic_normal"
        """Whether the desired shares draw from a logistic normal, not a Dirichlet."""
        if self.logistic:
            # the means start at 0, every zone's share the same; one spread for all, learnt
            # as an actor weight (the Dirichlet's actor keeps the keys it always had)
            with torch.no_grad():
                self.network.output_layer().bias.zero_()
            spread = torch.tensor(float(np.log(INITIAL_SPREAD)), device=self.device)
            self.network.register_parameter("log_std", torch.nn.Parameter(spread))
        self.critic = self.seeded(
            lambda: GraphCritic(n_zones, self.state_dim, graph, c.hidden, c.graph_layers),
            offset=1,
        ).to(self.device)
        self.actor_parameters = list(self.network.parameters())
        self.critic_parameters = list(self.critic.parameters())
        self.optimizer = make_adam(
            self.actor_parameters + self.critic_parameters, c.learning_rate, self.fused_adam
        )
        # the running rollout; it ends with every episode, where checkpoints are taken
        self._rollout: list[tuple[np.ndarray, np.ndarray, float, np.ndarray, bool]] = []

    # --- acting
    def _means_of(self, state: np.ndarray) -> np.ndarray:
        with torch.no_grad():
            return self.network(self._tensor(state[None])).double().cpu().numpy()

    def act(self, state: np.ndarray, mask: np.ndarray) -> np.ndarray:
        """Desired shares drawn with the learner's generator from the Dirichlet, or the
        logistic normal."""
        if not self.logistic:
            return super().act(state, mask)
        std = float(torch.exp(self.network.log_std.detach().double()))
        means = self._means_of(state)
        return sample_logistic_normal(means, std, np.ones_like(means, np.int8), self.rng)[0]

    def greedy(self, state: np.ndarray, mask: np.ndarray) -> np.ndarray:
        """The Dirichlet's mean, or the softmax of the logistic normal's means."""
        if not self.logistic:
            return super().greedy(state, mask)
        means = self._means_of(state)
        return masked_softmax(means, np.ones_like(means, np.int8))[0]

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
        self._rollout.append((state, np.asarray(actions), scaled, next_state, episode_over))
        self.steps += 1
        if episode_over or len(self._rollout) >= self.config.rollout_hours:
            self._update()
            self._rollout = []

    def _update(self) -> None:
        c = self.config
        states, shares, rewards, next_states, ends = zip(*self._rollout, strict=True)
        states_t = self._tensor(np.stack(states))
        with torch.no_grad():
            next_values = self.critic(self._tensor(np.stack(next_states)))
        values = self.critic(states_t)
        advantages, returns = gae(
            np.array(rewards), values.detach().double().cpu().numpy(),
            next_values.double().cpu().numpy(), np.array(ends), c.gamma, c.gae_lambda,
        )  # fmt: skip
        weights = self._tensor(np.stack(shares), torch.float64).unsqueeze(1)
        groups = torch.ones_like(weights, dtype=torch.int8)  # (B, 1, n): one simplex, the zones
        if self.logistic:
            means, log_std = self.network(states_t).unsqueeze(1), self.network.log_std
            log_probs = logistic_normal_log_prob(means, log_std, groups, weights)
            entropies = logistic_normal_entropy(log_std, groups).expand(len(weights))
        else:
            alpha = self.alphas(states_t).unsqueeze(1)
            log_probs = dirichlet_log_prob(alpha, groups, weights)
            entropies = dirichlet_entropy(alpha, groups)
        loss = a2c_loss(
            log_probs, entropies, values.double(), self._tensor(advantages, torch.float64),
            self._tensor(returns, torch.float64), c.value_coef, c.entropy_coef,
        ).float()  # fmt: skip
        self._entropy = entropies.detach().mean()
        # clipped apart: the critic's errors must not shrink the actor's steps
        self.step_optimizer(loss, (self.actor_parameters, self.critic_parameters))

    # --- checkpoints
    def state_dict(self) -> dict[str, Any]:
        """The actor's state and its optimiser (which holds the critic's moments too), and
        the critic's weights."""
        return {**super().state_dict(), "value": self.critic.state_dict()}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore what `state_dict` saved; a state that does not fit raises."""
        super().load_state_dict(state)
        self.critic.load_state_dict(state["value"])
