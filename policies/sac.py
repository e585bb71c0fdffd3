"""SAC: soft actor-critic over the idle fleet's desired Dirichlet, on graph networks.

The bi-level learner of Gammelli et al. (2023) and RL4AMOD: the actor
(`savmarl.policies.graph_rl.GraphActor`) gives one Dirichlet concentration per zone, the
desired distribution of the idle fleet, which the env's ``rebalance`` decision carries out by
a min-cost flow. Off-policy, from a replay buffer of (state, shares, reward, next state):

* **Critics.** Twin graph critics Q1, Q2 of the state and the action's shares, trained on
  ``r + gamma (min_k Qk'(s', a') - alpha log pi(a' | s'))`` with ``a' ~ pi(s')``, where Qk'
  are target copies that follow the critics by Polyak averaging (``tau``). Episodes end only
  by time limit, so every step bootstraps.
* **Actor.** ``alpha log pi(a~ | s) - min_k Qk(s, a~)`` with ``a~`` a reparameterised
  Dirichlet draw (`torch.distributions.Dirichlet.rsample`), so the gradient flows through the
  draw into the concentrations.
* **Temperature.** ``log alpha`` is learnt against a target entropy (automatic entropy tuning,
  Haarnoja et al. 2018): ``-log alpha (log pi(a~ | s) + H_target)``. The Dirichlet lives on
  an (n - 1)-dimensional simplex, where no distribution has more entropy than the uniform
  one, ``-log((n - 1)!)`` (-22.6 for 14 zones): SAC's usual target, minus the action's
  dimensions, would be out of reach and alpha would grow without end. So
  ``H_target = -log((n - 1)!) + target_entropy x (n - 1)``: the default -1 per dimension
  below the uniform Dirichlet is reached by concentrations of about 15 per zone whatever the
  city's size (each zone's share then spread by about a fifth of itself at 14 zones).
  ``learn_alpha=false`` keeps alpha at ``initial_alpha`` (RL4AMOD's fixed temperature).

The draws of an update come from a torch generator state of the learner's own (kept in the
checkpoint), the replay's batches and `act`'s draws from its numpy generator: a resumed run
repeats an uninterrupted one bit for bit. The losses are plain functions, checked by hand.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

import numpy as np
import torch
from torch import nn

from savmarl.policies.config import LearnerConfig
from savmarl.policies.graph_rl import GraphCritic, GraphDirichletLearner
from savmarl.policies.learning import check_finite, make_adam
from savmarl.policies.replay import TransitionRing


# ---------------------------------------------------------------- losses
def uniform_entropy(n_zones: int) -> float:
    """The entropy of the uniform Dirichlet over ``n_zones`` zones, ``-log((n - 1)!)``: the
    most any Dirichlet over them has (its density is (n - 1)! on the simplex)."""
    return -math.lgamma(n_zones)


def soft_targets(
    rewards: torch.Tensor,
    next_q1: torch.Tensor,
    next_q2: torch.Tensor,
    next_log_probs: torch.Tensor,
    alpha: float | torch.Tensor,
    gamma: float,
) -> torch.Tensor:
    """The critics' targets ``r + gamma (min(Q1', Q2') - alpha log pi(a' | s'))``."""
    return rewards + gamma * (torch.minimum(next_q1, next_q2) - alpha * next_log_probs)


def critic_loss(q1: torch.Tensor, q2: torch.Tensor, targets: torch.Tensor) -> torch.Tensor:
    """The sum of the twin critics' mean squared errors."""
    return ((q1 - targets) ** 2).mean() + ((q2 - targets) ** 2).mean()


def actor_loss(
    log_probs: torch.Tensor, q1: torch.Tensor, q2: torch.Tensor, alpha: float | torch.Tensor
) -> torch.Tensor:
    """``mean(alpha log pi(a~ | s) - min(Q1, Q2)(s, a~))``."""
    return (alpha * log_probs - torch.minimum(q1, q2)).mean()


def temperature_loss(
    log_alpha: torch.Tensor, log_probs: torch.Tensor, target_entropy: float
) -> torch.Tensor:
    """``-mean(log alpha (log pi + H_target))``: alpha grows while the entropy is below the
    target and shrinks above it."""
    return -(log_alpha * (log_probs.detach() + target_entropy)).mean()


# ---------------------------------------------------------------- replay
class ShareReplay(TransitionRing):
    """A ring of (state, shares, reward, next state) transitions, checkpointable.

    `savmarl.policies.replay.ReplayBuffer` keeps integer actions and next masks for the
    discrete decisions; the desired shares are floats and need no mask.
    """

    def __init__(self, capacity: int, state_dim: int, n_zones: int) -> None:
        super().__init__(
            capacity,
            {
                "states": ((state_dim,), np.float32),
                "shares": ((n_zones,), np.float32),
                "rewards": ((), np.float32),
                "next_states": ((state_dim,), np.float32),
            },
        )

    def add(
        self, state: np.ndarray, shares: np.ndarray, reward: float, next_state: np.ndarray
    ) -> None:
        """Store one transition, overwriting the oldest when full."""
        self._store(states=state, shares=shares, rewards=reward, next_states=next_state)


# ---------------------------------------------------------------- the learner
class SACLearner(GraphDirichletLearner):
    """SAC for the ``rebalance`` decision (the `savmarl.policies.learning.Learner`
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

        def critic() -> GraphCritic:
            return GraphCritic(
                n_zones, self.state_dim, graph, c.hidden, c.graph_layers, action_input=True
            )

        self.critics = nn.ModuleList(
            [self.seeded(critic, offset=1), self.seeded(critic, offset=2)]
        ).to(self.device)
        self.targets = copy.deepcopy(self.critics)
        self.targets.requires_grad_(False)
        self.critic_optimizer = make_adam(
            self.critics.parameters(), c.critic_learning_rate, self.fused_adam
        )
        self.log_alpha = torch.tensor(
            math.log(c.initial_alpha), dtype=torch.float64, device=self.device,
            requires_grad=True,
        )  # fmt: skip
        self.alpha_optimizer = torch.optim.Adam([self.log_alpha], lr=c.learning_rate)
        self.target_entropy = uniform_entropy(n_zones) + c.target_entropy * (n_zones - 1)
        """The Dirichlet's target entropy: the uniform one's plus ``target_entropy`` per
        dimension of the simplex."""
        self.replay = ShareReplay(c.buffer_size, self.state_dim, n_zones)
        self._draws = self._seeded_draws(c.seed)
        self.last_critic_loss = float("nan")

    # --- the update's own torch generator
    def _seeded_draws(self, seed: int) -> torch.Tensor:
        """A generator state seeded from the run's seed, of the learner's device."""
        with self._forked():
            if self.device.type == "cuda":
                torch.cuda.manual_seed(seed + 3)
                return torch.cuda.get_rng_state(self._cuda_index())
            torch.manual_seed(seed + 3)
            return torch.get_rng_state()

    def _cuda_index(self) -> int:
        return self.device.index if self.device.index is not None else torch.cuda.current_device()

    @contextmanager
    def _forked(self) -> Iterator[None]:
        devices = [self._cuda_index()] if self.device.type == "cuda" else []
        with torch.random.fork_rng(devices=devices):
            yield

    @contextmanager
    def _own_draws(self) -> Iterator[None]:
        """torch's generator of the device set to the learner's draws, then saved back;
        torch's global generators are left as they were."""
        with self._forked():
            if self.device.type == "cuda":
                torch.cuda.set_rng_state(self._draws, self._cuda_index())
                yield
                self._draws = torch.cuda.get_rng_state(self._cuda_index())
            else:
                torch.set_rng_state(self._draws)
                yield
                self._draws = torch.get_rng_state()

    @property
    def alpha(self) -> float:
        """The entropy temperature now."""
        return float(self.log_alpha.detach().exp())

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
        """Store the step; update every ``train_every`` steps from ``learning_starts`` on."""
        c = self.config
        self.replay.add(state, actions, reward * c.reward_scale, next_state)
        self.steps += 1
        if self.steps >= c.learning_starts and self.steps % c.train_every == 0:
            self._update()

    def _policy(self, states: torch.Tensor) -> torch.distributions.Dirichlet:
        return torch.distributions.Dirichlet(self.alphas(states))

    def _update(self) -> None:
        c = self.config
        batch = self.replay.sample(c.batch_size, self.rng)
        states, shares = self._tensor(batch["states"]), self._tensor(batch["shares"])
        rewards, next_states = self._tensor(batch["rewards"]), self._tensor(batch["next_states"])
        alpha = self.log_alpha.detach().exp().float()
        with self._own_draws():
            with torch.no_grad():
                following = self._policy(next_states)
                next_shares = following.sample()
                next_log_probs = following.log_prob(next_shares).float()
                next_q = [target(next_states, next_shares) for target in self.targets]
                targets = soft_targets(rewards, *next_q, next_log_probs, alpha, c.gamma)
            q1, q2 = (critic(states, shares) for critic in self.critics)
            loss_q = critic_loss(q1, q2, targets)
            self.last_critic_loss = float(loss_q.detach())
            check_finite(self.last_critic_loss, "the critics' loss", self.steps)
            self.critic_optimizer.zero_grad()
            loss_q.backward()
            critic_norm = nn.utils.clip_grad_norm_(self.critics.parameters(), c.max_grad_norm)
            self.critic_optimizer.step()
            # the actor, through a reparameterised draw; the critics only pass the gradient on
            policy = self._policy(states)
            drawn = policy.rsample()
            log_probs = policy.log_prob(drawn).float()
            self.critics.requires_grad_(False)
            q_drawn = [critic(states, drawn) for critic in self.critics]
        loss_pi = actor_loss(log_probs, *q_drawn, alpha)
        self.step_optimizer(loss_pi)
        self.critics.requires_grad_(True)
        self._grad_norms.append(critic_norm.detach())
        self._entropy = -log_probs.detach().mean()
        if c.learn_alpha:
            loss_alpha = temperature_loss(self.log_alpha, log_probs.double(), self.target_entropy)
            self.alpha_optimizer.zero_grad()
            loss_alpha.backward()
            self.alpha_optimizer.step()
        with torch.no_grad():
            for target, online in zip(
                self.targets.parameters(), self.critics.parameters(), strict=True
            ):
                target.lerp_(online, c.tau)

    # --- checkpoints
    def state_dict(self) -> dict[str, Any]:
        """The actor's state, the critics and their targets, the temperature, the optimisers,
        the replay buffer and the update's generator."""
        return {
            **super().state_dict(),
            "critics": self.critics.state_dict(),
            "target": self.targets.state_dict(),
            "critic_optimizer": self.critic_optimizer.state_dict(),
            "log_alpha": self.log_alpha.detach().clone(),
            "alpha_optimizer": self.alpha_optimizer.state_dict(),
            "replay": self.replay.state_dict(),
            "draws": self._draws.clone(),
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore what `state_dict` saved; a state that does not fit raises."""
        super().load_state_dict(state)
        for name, tensor in state["critics"].items():
            if isinstance(tensor, torch.Tensor) and not torch.isfinite(tensor).all():
                raise ValueError(f"weight critics.{name} holds NaN or infinite values")
        self.critics.load_state_dict(state["critics"])
        self.targets.load_state_dict(state["target"])
        self.critic_optimizer.load_state_dict(state["critic_optimizer"])
        log_alpha = state["log_alpha"]
        if not isinstance(log_alpha, torch.Tensor) or log_alpha.shape != ():
            raise ValueError(f"learner.log_alpha is {log_alpha!r}, expected a scalar tensor")
        if not torch.isfinite(log_alpha):
            raise ValueError("learner.log_alpha is not finite")
        with torch.no_grad():
            self.log_alpha.copy_(log_alpha)
        self.alpha_optimizer.load_state_dict(state["alpha_optimizer"])
        self.replay.load_state_dict(state["replay"])
        draws = state["draws"]
        if not isinstance(draws, torch.Tensor) or draws.dtype != torch.uint8:
            raise ValueError("learner.draws is not a generator state")
        self._draws = draws.clone()
