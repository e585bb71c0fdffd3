"""VDN: value decomposition for the zone learners (Sunehag et al. 2018).

The DQN of `savmarl.policies.learners` trains every zone's head on the whole shared reward, as
if each zone alone earned it. VDN instead reads the heads as the terms of one joint value,

    Q_tot(s, a) = sum over zones z of Q_z(s, a_z),

and fits that sum to ``r + gamma * sum_z max_a' Q_z^target(s', a')``, the maximum over the
next hour's allowed actions (the sum's maximum is the sum of the zones' maxima). Each zone
still acts greedily on its own head, so execution stays decentralised; only the training
target is joint. Everything else (replay, target network, exploration, the three ways of
sharing the weights) is the DQN's.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F

from savmarl.policies.learners import DQNLearner
from savmarl.policies.networks import masked


def vdn_targets(
    rewards: torch.Tensor, next_target: torch.Tensor, next_masks: torch.Tensor, gamma: float
) -> torch.Tensor:
    """(B,) joint targets ``r + gamma * sum_z max_{allowed a'} Q_target(s', z, a')``."""
    best = masked(next_target, next_masks).max(dim=2).values
    return rewards + gamma * best.sum(dim=1)


def joint_values(q: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
    """(B,) ``Q_tot``: the chosen actions' per-zone values (B, n, A) summed over zones."""
    return q.gather(2, actions.unsqueeze(2)).squeeze(2).sum(dim=1)


class VDNLearner(DQNLearner):
    """DQN whose per-zone values sum to the joint value trained on the shared reward."""

    def _update(self) -> None:
        batch = self.buffer.sample(self.config.batch_size, self.rng)
        states = self._tensor(batch["states"])
        actions = self._tensor(batch["actions"], torch.int64)
        q_total = joint_values(self.network(states), actions)
        with torch.no_grad():
            next_target = self.target(self._tensor(batch["next_states"]))
            targets = vdn_targets(
                self._tensor(batch["rewards"]), next_target,
                self._tensor(batch["next_masks"], torch.int8), self.config.gamma,
            )  # fmt: skip
        self.step_optimizer(F.smooth_l1_loss(q_total, targets))
