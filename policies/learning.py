"""The interface every learner offers training, and the plumbing they share.

`Learner` is what `savmarl.policies.training.train` and the trained policies call: acting,
observing, the exploration schedule, and a state dict that resumes bit for bit. `TorchLearner`
holds what DQN, Double DQN, REINFORCE, VDN and PPO share: the sizes, the device and tensors,
the seeded initialisation, the optimiser and its clipped step, the learner's own generator,
the counters, and the state dict of all of those. An algorithm adds its networks, its acting
and its update, and registers itself in `savmarl.policies.algorithms`.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from typing import Any, ClassVar, Protocol, runtime_checkable

import numpy as np
import torch

from savmarl.errors import SavmarlError
from savmarl.policies.config import LearnerConfig
from savmarl.scenario import Scenario


class TrainingError(SavmarlError, RuntimeError):
    """Training produced a non-finite loss or reward."""


def check_finite(value: float, what: str, step: int) -> None:
    """Stop training with a clear error if ``value`` is NaN or infinite."""
    if not np.isfinite(value):
        raise TrainingError(f"{what} is {value} at training step {step}; training stopped")


def as_array(value: Any, dtype: Any) -> np.ndarray:
    """A saved array (a tensor, or a numpy array in older checkpoints) as numpy, exactly."""
    if isinstance(value, torch.Tensor):
        value = value.detach().cpu().numpy()
    array = np.asarray(value)
    if array.dtype != np.dtype(dtype):
        raise ValueError(f"an array of dtype {array.dtype}, expected {np.dtype(dtype)}")
    return array.copy()


def make_adam(parameters: Iterable[torch.nn.Parameter], learning_rate: float, fused: bool = True):
    """Adam with its fused kernel (one call for every tensor: about a third faster than the
    per-tensor loop for these small networks), or the multi-tensor one where fused is not
    available. ``fused=False``: torch's default per-tensor Adam."""
    parameters = list(parameters)
    if not fused:
        return torch.optim.Adam(parameters, lr=learning_rate)
    try:
        return torch.optim.Adam(parameters, lr=learning_rate, fused=True)
    except (RuntimeError, TypeError, ValueError):
        return torch.optim.Adam(parameters, lr=learning_rate, foreach=True)


@runtime_checkable
class Learner(Protocol):
    """What training and the trained policies ask of a learner.

    Actions are in the env's form (`savmarl.envs.decisions`): (n,) indices for the
    ``destination`` decision, (n, A) weights or (n,) shares for the others.
    """

    n_zones: int
    n_actions: int
    steps: int
    """Environment steps observed."""
    updates: int
    """Gradient steps taken."""
    last_loss: float
    """The last update's loss (nan before the first)."""
    network: torch.nn.Module
    """The acting network, whose weights a run's checkpoint selection copies."""

    def act(self, state: np.ndarray, mask: np.ndarray) -> np.ndarray:
        """The action to train with: explore, or sample the policy."""

    def greedy(self, state: np.ndarray, mask: np.ndarray) -> np.ndarray:
        """The action to evaluate and deploy: no exploration, no draw from the generator."""

    def observe(
        self, state: np.ndarray, mask: np.ndarray, actions: np.ndarray, reward: float,
        next_state: np.ndarray, next_mask: np.ndarray, episode_over: bool,
    ) -> None:  # fmt: skip
        """Learn from one step, when the algorithm's schedule says so."""

    def exploration(self) -> float:
        """The exploration rate now (nan for a learner without one)."""

    def state_dict(self) -> dict[str, Any]:
        """Everything resuming needs, as tensors and plain data."""

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore what `state_dict` saved; a state that does not fit raises."""


class TorchLearner:
    """The shared plumbing of savmarl's torch learners; see the module docstring.

    A subclass builds its acting network in ``__init__`` with `seeded`, then calls
    `set_network`, and steps with `step_optimizer`. Its extra state goes in `state_dict` and
    `load_state_dict` on top of this class's.
    """

    fused_adam: ClassVar[bool] = True
    """Whether the optimiser is the fused Adam (`make_adam`)."""
    checked_sizes: ClassVar[tuple[str, ...]] = ()
    """Attributes saved beside the state (after this class's entries) and compared on loading,
    where a checkpoint built for other values is a `ValueError` naming the first that differs:
    ``("state_dim", "decision")`` for the learners whose networks depend on them."""

    def __init__(
        self, n_zones: int, n_actions: int, config: LearnerConfig, state_dim: int | None = None
    ) -> None:
        self.config = config
        self.n_zones, self.n_actions = n_zones, n_actions
        self.state_dim = 3 * n_zones if state_dim is None else int(state_dim)
        """Width of the global state the learner reads (3n: the study's observation)."""
        self.device = torch.device(config.device)
        self.rng = np.random.default_rng(config.seed)
        self.steps = 0
        """Env steps observed so far."""
        self.episode_steps = config.episode_hours
        """Decision steps per training episode: the env's, which `learner_for_env` sets (the
        config's ``episode_hours`` at hourly steps until then)."""
        self.updates = 0
        self.last_loss = float("nan")
        self._grad_norms: list[torch.Tensor] = []  # the last step's, before clipping

    @property
    def last_grad_norm(self) -> float:
        """The last update's gradient norm before clipping, over all its parameters (nan
        before the first update). Kept as tensors and read here: no device sync per step."""
        if not self._grad_norms:
            return float("nan")
        return float(torch.stack([n.double() for n in self._grad_norms]).square().sum().sqrt())

    @classmethod
    def build(
        cls, n_zones: int, n_actions: int, config: LearnerConfig, *, state_dim: int | None,
        stay: np.ndarray | None, decision: str, scenario: Scenario | None,
    ) -> TorchLearner:  # fmt: skip
        """A learner for an env of these sizes (`savmarl.policies.factory.make_learner`). A
        learner that needs more of the env (its decision, the zone graph) overrides this."""
        return cls(n_zones, n_actions, config, state_dim, stay)

    def seeded(self, build: Callable[[], torch.nn.Module], offset: int = 0) -> torch.nn.Module:
        """``build()`` initialised from the run's seed (plus ``offset``), without touching
        torch's global generator."""
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(self.config.seed + offset)
            return build()

    def set_network(self, network: torch.nn.Module) -> None:
        """Make ``network`` the acting network, on the device, with its optimiser."""
        self.network = network.to(self.device)
        self.optimizer = make_adam(
            self.network.parameters(), self.config.learning_rate, self.fused_adam
        )

    def _tensor(self, array: np.ndarray, dtype: torch.dtype = torch.float32) -> torch.Tensor:
        return torch.as_tensor(array, dtype=dtype, device=self.device)

    def exploration(self) -> float:
        """No exploration schedule: nan."""
        return float("nan")

    def step_optimizer(
        self, loss: torch.Tensor, groups: Iterable[Iterable[torch.nn.Parameter]] | None = None
    ) -> None:
        """One gradient step on ``loss``, its gradient norm clipped to ``max_grad_norm`` over
        all parameters, or over each of ``groups`` apart."""
        self.last_loss = float(loss.detach())
        check_finite(self.last_loss, "the loss", self.steps)
        self.optimizer.zero_grad()
        loss.backward()
        # clipping returns each group's norm before clipping: kept for the training log
        self._grad_norms = [
            torch.nn.utils.clip_grad_norm_(group, self.config.max_grad_norm).detach()
            for group in (groups if groups is not None else [self.network.parameters()])
        ]
        self.optimizer.step()
        self.updates += 1

    def state_dict(self) -> dict[str, Any]:
        """Network, optimiser, generator, counters: everything resuming needs."""
        return {
            "network": self.network.state_dict(),
            "optimizer": self.optimizer.state_dict(),
            "rng": self.rng.bit_generator.state,
            "steps": self.steps,
            "updates": self.updates,
            **{key: getattr(self, key) for key in self.checked_sizes},
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore what `state_dict` saved; other `checked_sizes` are a `ValueError`."""
        for key in self.checked_sizes:
            mine = getattr(self, key)
            if state.get(key) != mine:
                raise ValueError(f"learner.{key} is {state.get(key)!r}, expected {mine!r}")
        self.network.load_state_dict(state["network"])
        self.optimizer.load_state_dict(state["optimizer"])
        self.rng.bit_generator.state = state["rng"]
        self.steps, self.updates = state["steps"], state["updates"]
