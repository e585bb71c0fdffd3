"""Uniform replay buffers of planner transitions, in numpy, checkpointable.

`TransitionRing` is the ring itself: named arrays of one row a transition, uniform sampling, and
a checkpoint that checks what it restores. `ReplayBuffer` holds the discrete decisions' integer
actions and next masks (DQN, Double DQN, VDN); SAC's replay of desired shares
(`savmarl.policies.sac.ShareReplay`) is the same ring over other arrays.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch


class TransitionRing:
    """A fixed-capacity ring of transitions, one row of each named array a transition.

    Episodes end only by time limit, so every transition bootstraps from its next state.
    """

    def __init__(self, capacity: int, fields: dict[str, tuple[tuple[int, ...], Any]]) -> None:
        """``fields``: name -> (the shape of one transition's entry, dtype), in order."""
        self.capacity = capacity
        self.names = tuple(fields)
        for name, (shape, dtype) in fields.items():
            setattr(self, name, np.zeros((capacity, *shape), dtype))
        self.size = 0
        self.position = 0

    def __len__(self) -> int:
        return self.size

    def _store(self, **row: Any) -> None:
        """Store one transition (every field by name), overwriting the oldest when full."""
        i = self.position
        for name in self.names:
            getattr(self, name)[i] = row[name]
        self.position = (i + 1) % self.capacity
        self.size = min(self.size + 1, self.capacity)

    def sample(self, batch_size: int, rng: np.random.Generator) -> dict[str, np.ndarray]:
        """A uniform batch drawn with ``rng``."""
        index = rng.integers(0, self.size, batch_size)
        return {name: getattr(self, name)[index] for name in self.names}

    def state_dict(self) -> dict[str, Any]:
        """The filled part of the buffer and its write position.

        The arrays are saved as tensors, which torch's weights-only unpickler reads without
        running any code.
        """
        filled = slice(0, self.size)
        arrays = {n: torch.from_numpy(getattr(self, n)[filled].copy()) for n in self.names}
        return {"capacity": self.capacity, "size": self.size, "position": self.position, **arrays}

    def check_values(self, name: str, value: np.ndarray) -> None:
        """Refuse values of ``name`` that no run stores: here, NaN or infinite floats."""
        if value.dtype.kind == "f" and not np.isfinite(value).all():
            raise ValueError(f"replay buffer {name} holds NaN or infinite values")

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore what `state_dict` saved into a buffer of the same capacity and shapes.

        A mismatch (capacity, sizes, shapes, dtypes) or a value `check_values` refuses raises
        `ValueError`.
        """
        if state["capacity"] != self.capacity:
            raise ValueError(f"replay buffer capacity {state['capacity']} != {self.capacity}")
        size, position = state["size"], state["position"]
        for name, value in (("size", size), ("position", position)):
            if not isinstance(value, int) or not 0 <= value <= self.capacity:
                raise ValueError(f"replay buffer {name} {value!r} is not in 0..{self.capacity}")
        arrays = {}
        for name in self.names:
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
            self.check_values(name, value)
            arrays[name] = value
        for name, value in arrays.items():
            getattr(self, name)[:size] = value
        self.size, self.position = size, position


class ReplayBuffer(TransitionRing):
    """The ring of (state, actions, reward, next_state, next_mask) transitions of the discrete
    decisions."""

    def __init__(self, capacity: int, state_dim: int, n_zones: int, n_actions: int) -> None:
        super().__init__(
            capacity,
            {
                "states": ((state_dim,), np.float32),
                "actions": ((n_zones,), np.int64),
                "rewards": ((), np.float32),
                "next_states": ((state_dim,), np.float32),
                "next_masks": ((n_zones, n_actions), np.int8),
            },
        )

    def add(
        self,
        state: np.ndarray,
        actions: np.ndarray,
        reward: float,
        next_state: np.ndarray,
        next_mask: np.ndarray,
    ) -> None:
        """Store one transition, overwriting the oldest when full."""
        self._store(
            states=state, actions=actions, rewards=reward, next_states=next_state,
            next_masks=next_mask,
        )  # fmt: skip

    def check_values(self, name: str, value: np.ndarray) -> None:
        """Beyond the ring's check: actions within the table and masks of 0 and 1, as an
        index out of range would fail deep in a later update, far from the file."""
        super().check_values(name, value)
        high = {"actions": self.next_masks.shape[-1] - 1, "next_masks": 1}.get(name)
        if high is not None and value.size and (value.min() < 0 or value.max() > high):
            bad = value[(value < 0) | (value > high)].flat[0]
            raise ValueError(f"replay buffer {name} holds {bad}, expected values in 0..{high}")
