"""DQN, Double DQN and REINFORCE over per-zone outputs (B, n, A), in torch.

Each zone's action is one head of the network; all heads share the hour's reward. The targets
and losses are plain functions so they can be checked on hand-made batches.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch
import torch.nn.functional as F

from savmarl.policies.config import LearnerConfig
from savmarl.policies.learning import TorchLearner, as_array, check_finite, make_adam
from savmarl.policies.networks import ZoneNetwork, masked, mlp
from savmarl.policies.replay import ReplayBuffer


# ---------------------------------------------------------------- targets and losses
def dqn_targets(
    rewards: torch.Tensor,
    next_online: torch.Tensor,
    next_target: torch.Tensor,
    next_masks: torch.Tensor,
    gamma: float,
    double: bool,
) -> torch.Tensor:
    """Per-zone targets (B, n): r + gamma * Q_target(s', a*), a* among the allowed actions.

    DQN takes a* = argmax of the target network; Double DQN takes a* = argmax of the online
    network and evaluates it with the target network.
    """
    chooser = next_online if double else next_target
    best = masked(chooser, next_masks).argmax(dim=2, keepdim=True)
    next_value = next_target.gather(2, best).squeeze(2)
    return rewards.unsqueeze(1) + gamma * next_value


def discounted_returns(rewards: np.ndarray, gamma: float) -> np.ndarray:
    """G_t = sum_k gamma^k r_{t+k} for one episode."""
    returns = np.zeros(len(rewards))
    running = 0.0
    for t in range(len(rewards) - 1, -1, -1):
        running = rewards[t] + gamma * running
        returns[t] = running
    return returns


def reinforce_loss(log_probs: torch.Tensor, advantages: torch.Tensor) -> torch.Tensor:
    """Policy-gradient loss from the joint log-probabilities (T,) of an episode's actions."""
    return -(log_probs * advantages.detach()).sum() / len(advantages)


def reinforce_advantages(
    returns: np.ndarray, baseline: np.ndarray | None, rate: float = 0.1
) -> tuple[np.ndarray, np.ndarray]:
    """Advantages against a per-hour baseline, and the updated baseline.

    Returns to go shrink towards an episode's end, so a single baseline for the whole episode
    would favour whatever was done late; the baseline is instead a moving average of the
    return at each hour of the episode. The advantages are scaled to unit spread.
    """
    if baseline is None or len(baseline) != len(returns):
        baseline = returns.copy()
    advantages = returns - baseline
    spread = advantages.std()
    if spread > 0:
        advantages = advantages / spread
    return advantages, baseline + rate * (returns - baseline)


STAY_MARGIN = 1.0
"""The output bias by which "stay" starts ahead of each zone's other actions."""
STAY_SHRINK = 0.01
"""Starting from "stay", the last layer's initial weights are shrunk by this factor, so the
state moves the initial outputs by far less than the margin."""


# ---------------------------------------------------------------- learners
class ZoneLearner(TorchLearner):
    """A learner over `ZoneNetwork`'s per-zone outputs (B, n, A): DQN, Double DQN, VDN and
    REINFORCE."""

    def __init__(
        self,
        n_zones: int,
        n_actions: int,
        config: LearnerConfig,
        sharing: str,
        state_dim: int | None = None,
        stay: np.ndarray | None = None,
        zone_bias: bool = False,
    ) -> None:
        super().__init__(n_zones, n_actions, config, state_dim)
        self.zone_bias = zone_bias
        network = self.seeded(
            lambda: ZoneNetwork(
                n_zones, n_actions, sharing, config.hidden, self.state_dim, zone_bias
            )
        )
        if zone_bias:
            # "stay" is action 0 of a nearest-zones table; a caller with another table says so
            stay = np.zeros(n_zones, np.int64) if stay is None else np.asarray(stay)
            with torch.no_grad():
                network.zone_bias[torch.arange(n_zones), torch.as_tensor(stay)] = STAY_MARGIN
                for parameter in network.body[-1].parameters():
                    parameter.mul_(STAY_SHRINK)
        self.set_network(network)

    def _outputs(self, state: np.ndarray) -> torch.Tensor:
        with torch.no_grad():
            return self.network(self._tensor(state[None]))[0]

    def greedy(self, state: np.ndarray, mask: np.ndarray) -> np.ndarray:
        """(n,) the best allowed action of each zone."""
        values = masked(self._outputs(state), self._tensor(mask, torch.int8))
        return values.argmax(dim=1).cpu().numpy()


class DQNLearner(ZoneLearner):
    """DQN with a target network and a replay buffer."""

    double: bool = False
    """Double DQN: the online network chooses the next action, the target network values it."""

    def __init__(
        self,
        n_zones: int,
        n_actions: int,
        config: LearnerConfig,
        state_dim: int | None = None,
        stay: np.ndarray | None = None,
    ) -> None:
        """``stay``: each zone's "stay" action index (default 0, a nearest-zones table's),
        favoured at the start under ``config.start_from_stay``."""
        bias = config.start_from_stay
        super().__init__(n_zones, n_actions, config, config.sharing, state_dim, stay, bias)
        self.target = self.seeded(
            lambda: ZoneNetwork(
                n_zones, n_actions, config.sharing, config.hidden, self.state_dim, bias
            )
        ).to(self.device)
        self.target.load_state_dict(self.network.state_dict())
        self.buffer = ReplayBuffer(config.buffer_size, self.state_dim, n_zones, n_actions)

    @property
    def total_steps(self) -> int:
        """The run's env steps: its episodes ("weeks") of `episode_steps` steps each."""
        return self.config.weeks * self.episode_steps

    def exploration(self) -> float:
        """Epsilon now: linear decay over ``epsilon_fraction`` of the run."""
        c = self.config
        span = max(1.0, c.epsilon_fraction * self.total_steps)
        progress = min(1.0, self.steps / span)
        return c.epsilon_start + progress * (c.epsilon_end - c.epsilon_start)

    def act(self, state: np.ndarray, mask: np.ndarray) -> np.ndarray:
        """epsilon-greedy per zone over the allowed actions."""
        actions = self.greedy(state, mask)
        explore = self.rng.random(self.n_zones) < self.exploration()
        keys = np.where(mask == 1, self.rng.random(mask.shape), -1.0)
        return np.where(explore, keys.argmax(axis=1), actions)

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
        """Store the transition and learn from a batch when due."""
        c = self.config
        self.buffer.add(state, actions, reward * c.reward_scale, next_state, next_mask)
        self.steps += 1
        if self.steps >= c.learning_starts and self.steps % c.train_every == 0:
            if c.learning_rate_decay != 1.0:
                self._decay_learning_rate()
            self._update()
            if c.target_tau > 0.0:
                self._move_target(c.target_tau)
        if c.target_tau == 0.0 and self.steps % c.target_update_every == 0:
            self.target.load_state_dict(self.network.state_dict())

    def _decay_learning_rate(self) -> None:
        """The learning rate falls linearly over the run's steps, from ``learning_rate`` to
        ``learning_rate_decay`` of it: a function of the step count alone, so a resumed run
        takes the same steps."""
        c = self.config
        progress = min(1.0, self.steps / max(1, self.total_steps))
        rate = c.learning_rate * (1.0 - (1.0 - c.learning_rate_decay) * progress)
        for group in self.optimizer.param_groups:
            group["lr"] = rate

    def _move_target(self, tau: float) -> None:
        """Polyak averaging: the target's weights move ``tau`` of the way to the online
        network's."""
        with torch.no_grad():
            for target, online in zip(
                self.target.parameters(), self.network.parameters(), strict=True
            ):
                target.lerp_(online, tau)

    def _update(self) -> None:
        batch = self.buffer.sample(self.config.batch_size, self.rng)
        states = self._tensor(batch["states"])
        next_states = self._tensor(batch["next_states"])
        actions = self._tensor(batch["actions"], torch.int64)
        double = self.double
        if double:  # one pass of the online network over both halves of the batch
            both = self.network(torch.cat([states, next_states]))
            online, next_online = both[: len(states)], both[len(states) :].detach()
        else:
            online = self.network(states)
        q = online.gather(2, actions.unsqueeze(2)).squeeze(2)
        with torch.no_grad():
            next_target = self.target(next_states)
            next_online = next_online if double else next_target
            targets = dqn_targets(
                self._tensor(batch["rewards"]), next_online, next_target,
                self._tensor(batch["next_masks"], torch.int8), self.config.gamma, double,
            )  # fmt: skip
        self.step_optimizer(F.smooth_l1_loss(q, targets))

    def state_dict(self) -> dict[str, Any]:
        state = super().state_dict()
        state["target"] = self.target.state_dict()
        state["buffer"] = self.buffer.state_dict()
        return state

    def load_state_dict(self, state: dict[str, Any]) -> None:
        super().load_state_dict(state)
        self.target.load_state_dict(state["target"])
        self.buffer.load_state_dict(state["buffer"])


class DoubleDQNLearner(DQNLearner):
    """Double DQN (van Hasselt et al. 2016): DQN with the online network's choice of the next
    action, valued by the target network."""

    double = True


class ReinforceLearner(ZoneLearner):
    """REINFORCE: a softmax policy per zone, learnt from whole episodes' returns to go.

    Once ``episodes_per_batch`` episodes are gathered, their returns to go are computed over
    each whole episode (no truncation), a baseline is subtracted (``config.baseline``), and
    the policy takes one gradient step per chunk of ``update_hours`` consecutive hours, chunk
    after chunk. With ``baseline="value"`` a value network of the state is fitted to the
    returns on the same chunks.
    """

    def __init__(
        self,
        n_zones: int,
        n_actions: int,
        config: LearnerConfig,
        state_dim: int | None = None,
        stay: np.ndarray | None = None,
    ) -> None:
        super().__init__(n_zones, n_actions, config, config.sharing, state_dim, stay)
        self.baseline: np.ndarray | None = None
        # (state, mask, actions, reward) of the running episode; episodes end at week ends,
        # where checkpoints are taken, so the running one is never part of a checkpoint
        self._episode: list[tuple[np.ndarray, np.ndarray, np.ndarray, float]] = []
        # whole episodes waiting for their batch to fill: saved in checkpoints
        self._pending: list[dict[str, np.ndarray]] = []
        self.value: torch.nn.Module | None = None
        if config.baseline == "value":
            # seeded apart from the policy's initialisation
            self.value = self.seeded(lambda: mlp((self.state_dim, *config.hidden, 1)), 1)
            self.value.to(self.device)
            self.value_optimizer = make_adam(self.value.parameters(), config.learning_rate)

    def probabilities(self, state: np.ndarray, mask: np.ndarray) -> np.ndarray:
        """(n, A) the policy's softmax over each zone's allowed actions."""
        logits = masked(self._outputs(state), self._tensor(mask, torch.int8))
        return torch.softmax(logits.double(), dim=1).cpu().numpy()

    def act(self, state: np.ndarray, mask: np.ndarray) -> np.ndarray:
        """Sample each zone's action from the policy."""
        probabilities = self.probabilities(state, mask)
        cumulative = probabilities.cumsum(axis=1)
        draws = self.rng.random((self.n_zones, 1)) * cumulative[:, -1:]
        chosen = (draws < cumulative).argmax(axis=1)  # first action whose cumulative exceeds
        return np.where(mask[np.arange(self.n_zones), chosen] == 1, chosen, mask.argmax(axis=1))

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
        """Remember the step; at an episode's end that fills the batch, learn from it."""
        self._episode.append((state, mask, actions, reward * self.config.reward_scale))
        self.steps += 1
        if episode_over:
            states, masks, chosen, rewards = zip(*self._episode, strict=True)
            self._pending.append(
                {
                    "states": np.stack(states).astype(np.float32),
                    "masks": np.stack(masks).astype(np.int8),
                    "actions": np.stack(chosen).astype(np.int64),
                    "rewards": np.array(rewards, np.float64),
                }
            )
            self._episode = []
            if len(self._pending) >= self.config.episodes_per_batch:
                self._update(self._pending)
                self._pending = []

    def _advantages(self, episode: dict[str, np.ndarray], returns: np.ndarray) -> np.ndarray:
        kind = self.config.baseline
        if kind == "hour":
            advantages, self.baseline = reinforce_advantages(returns, self.baseline)
            return advantages
        if kind == "value":
            with torch.no_grad():
                values = self.value(self._tensor(episode["states"])).squeeze(1)
            advantages = returns - values.double().cpu().numpy()
            spread = advantages.std()
            return advantages / spread if spread > 0 else advantages
        return returns

    def _update(self, episodes: list[dict[str, np.ndarray]]) -> None:
        hours = self.config.update_hours
        for episode in episodes:
            returns = discounted_returns(episode["rewards"], self.config.gamma)
            advantages = self._advantages(episode, returns)
            for start in range(0, len(returns), hours):
                chunk = slice(start, start + hours)
                states = self._tensor(episode["states"][chunk])
                logits = masked(
                    self.network(states), self._tensor(episode["masks"][chunk], torch.int8)
                )
                log_probs = torch.log_softmax(logits, dim=2)
                chosen = self._tensor(episode["actions"][chunk], torch.int64).unsqueeze(2)
                joint = log_probs.gather(2, chosen).squeeze(2).sum(dim=1)  # zones independent
                self.step_optimizer(reinforce_loss(joint, self._tensor(advantages[chunk])))
                if self.value is not None:
                    self._fit_value(states, returns[chunk])

    def _fit_value(self, states: torch.Tensor, returns: np.ndarray) -> None:
        loss = F.smooth_l1_loss(self.value(states).squeeze(1), self._tensor(returns))
        check_finite(float(loss.detach()), "the value loss", self.steps)
        self.value_optimizer.zero_grad()
        loss.backward()
        torch.nn.utils.clip_grad_norm_(self.value.parameters(), self.config.max_grad_norm)
        self.value_optimizer.step()

    def state_dict(self) -> dict[str, Any]:
        state = super().state_dict()
        # tensors, not numpy arrays: checkpoints load with torch's weights-only unpickler
        state["baseline"] = (
            None if self.baseline is None else torch.from_numpy(self.baseline.copy())
        )
        state["pending"] = [
            {name: torch.from_numpy(array.copy()) for name, array in episode.items()}
            for episode in self._pending
        ]
        if self.value is not None:
            state["value"] = self.value.state_dict()
            state["value_optimizer"] = self.value_optimizer.state_dict()
        return state

    def load_state_dict(self, state: dict[str, Any]) -> None:
        super().load_state_dict(state)
        baseline = state["baseline"]
        self.baseline = None if baseline is None else as_array(baseline, np.float64)
        dtypes = {"states": np.float32, "masks": np.int8, "actions": np.int64,
                  "rewards": np.float64}  # fmt: skip
        self._pending = [
            {name: as_array(episode[name], dtype) for name, dtype in dtypes.items()}
            for episode in state.get("pending", [])
        ]
        if self.value is not None:
            self.value.load_state_dict(state["value"])
            self.value_optimizer.load_state_dict(state["value_optimizer"])
