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
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch

from savmarl.policies.config import LearnerConfig
from savmarl.policies.graph_rl import GraphCritic, GraphDirichletLearner
from savmarl.policies.learning import make_adam
from savmarl.policies.ppo import dirichlet_entropy, dirichlet_log_prob, gae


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
        alpha = self.alphas(states_t).unsqueeze(1)  # (B, 1, n): one Dirichlet over the zones
        groups = torch.ones_like(alpha, dtype=torch.int8)
        weights = self._tensor(np.stack(shares), torch.float64).unsqueeze(1)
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
