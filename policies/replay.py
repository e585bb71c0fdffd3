"""A uniform replay buffer of planner transitions, in numpy, checkpointable."""

from __future__ import annotations

from typing import Any

import numpy as np
import torch

_ARRAYS = ("states", "actions", "rewards", "next_states", "next_masks")


class ReplayBuffer:
    """Fixed-capacity ring of (state, actions, reward, next_state, next_mask) transitions.

    Episodes end only by time limit, so every transition bootstraps from its next state.
    """

    def __init__(self, capacity: int, state_dim: int, n_zones: int, n_actions: int) -> None:
        self.capacity = capacity
        self.states = np.zeros((capacity, state_dim), np.float32)
        self.actions = np.zeros((capacity, n_zones), np.int64)
        self.rewards = np.zeros(capacity, np.float32)
        self.next_states = np.zeros((capacity, state_dim), np.float32)
        self.next_masks = np.zeros((capacity, n_zones, n_actions), np.int8)
        self.size = 0
        self.position = 0

    def __len__(self) -> int:
        return self.size

    def add(
        self,
        state: np.ndarray,
        actions: np.ndarray,
        reward: float,
        next_state: np.ndarray,
        next_mask: np.ndarray,
    ) -> None:
        """Store one transition, overwriting the oldest when full."""
        i = self.position
        self.states[i] = state
        self.actions[i] = actions
        self.rewards[i] = reward
        self.next_states[i] = next_state
        self.next_masks[i] = next_mask
        self.position = (i + 1) % self.capacity
        self.size = min(self.size + 1, self.capacity)

    def sample(self, batch_size: int, rng: np.random.Generator) -> dict[str, np.ndarray]:
        """A uniform batch drawn with ``rng``."""
        index = rng.integers(0, self.size, batch_size)
        return {
            "states": self.states[index],
            "actions": self.actions[index],
            "rewards": self.rewards[index],
            "next_states": self.next_states[index],
            "next_masks": self.next_masks[index],
        }

    def state_dict(self) -> dict[str, Any]:
        """The filled part of the buffer and its write position.

        The arrays are saved as tensors, which torch's weights-only unpickler reads without
        running any code.
        """
        filled = slice(0, self.size)
        arrays = {name: torch.from_numpy(getattr(self, name)[filled].copy()) for name in _ARRAYS}
        return {"capacity": self.capacity, "size": self.size, "position": self.position, **arrays}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore what `state_dict` saved into a buffer of the same capacity and shapes.

        A mismatch (capacity, sizes, shapes, dtypes) raises `ValueError`.
        """
        if state["capacity"] != self.capacity:
            raise ValueError(f"replay buffer capacity {state['capacity']} != {self.capacity}")
        size, position = state["size"], state["position"]
        for name, value in (("size", size), ("position", position)):
            if not isinstance(value, int) or not 0 <= value <= self.capacity:
                raise ValueError(f"replay buffer {name} {value!r} is not in 0..{self.capacity}")
        arrays = {}
        for name in _ARRAYS:
            value = state[name]
            if isinstance(value, torch.Tensor):
                value = value.detach().cpu().numpy()
            target = getattr(self, name)
            value = np.asarray(value)
            if value.shape != (size, *target.shape[1:]) or value.dtype != target.dtype:
                raise ValueError(
                    f"replay buffer {name} of shape {value.shape} and dtype {value.dtype}, "
                    f"expected {(size, *target.shape[1:])} and {target.dtype}"
                )
            if value.dtype.kind == "f" and not np.isfinite(value).all():
                raise ValueError(f"replay buffer {name} holds NaN or infinite values")
            # an index out of range would fail deep in a later update, far from the file
            high = {"actions": self.next_masks.shape[-1] - 1, "next_masks": 1}.get(name)
            if high is not None and value.size and (value.min() < 0 or value.max() > high):
                bad = value[(value < 0) | (value > high)].flat[0]
                raise ValueError(f"replay buffer {name} holds {bad}, expected values in 0..{high}")
            arrays[name] = value
        for name, value in arrays.items():
            getattr(self, name)[:size] = value
        self.size, self.position = size, position
