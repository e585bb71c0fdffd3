"""The study's network, 3n -> 120 -> 120 -> n x A with ReLU, in three ways of sharing it.

Every variant maps a batch of global states (B, S) to per-zone outputs (B, n, A), so the
learning algorithms do not care how the weights are shared. S is the state's width: 3n for the
study's observation (below), 6n + 5 for the extended one.

* ``centralised``: one network for the planner whose n x A head gives every zone's outputs
  (the study's view).
* ``shared``: one network 4n -> 120 -> 120 -> A applied to each zone's observation, the global
  state plus the zone's one-hot (parameter sharing, as on the parallel env).
* ``independent``: one network 3n -> 120 -> 120 -> A per zone, evaluated together as a batch.
"""

from __future__ import annotations

import math

import torch
from torch import nn

from savmarl.vocabulary import SHARING


def mlp(sizes: tuple[int, ...]) -> nn.Sequential:
    """Linear layers of the given sizes with ReLU between them (none after the last)."""
    layers: list[nn.Module] = []
    for i, (fan_in, fan_out) in enumerate(zip(sizes[:-1], sizes[1:], strict=True)):
        layers.append(nn.Linear(fan_in, fan_out))
        if i < len(sizes) - 2:
            layers.append(nn.ReLU())
    return nn.Sequential(*layers)


_mlp = mlp  # the name it had before it was public


class _ZoneLinear(nn.Module):
    """n independent linear layers applied to n inputs at once: (B, n, in) -> (B, n, out)."""

    def __init__(self, n: int, fan_in: int, fan_out: int) -> None:
        super().__init__()
        bound = 1 / math.sqrt(fan_in)  # the same initialisation as nn.Linear
        self.weight = nn.Parameter(torch.empty(n, fan_in, fan_out).uniform_(-bound, bound))
        self.bias = nn.Parameter(torch.empty(n, fan_out).uniform_(-bound, bound))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return torch.einsum("bni,nio->bno", x, self.weight) + self.bias


class ZoneNetwork(nn.Module):
    """Per-zone outputs (B, n, A) from global states (B, S); see the module docstring.

    ``state_dim`` is S (default 3n, the study's state).
    """

    def __init__(
        self,
        n_zones: int,
        n_actions: int,
        sharing: str,
        hidden: tuple[int, ...] = (120, 120),
        state_dim: int | None = None,
        zone_bias: bool = False,
    ) -> None:
        super().__init__()
        if sharing not in SHARING:
            raise ValueError(f"sharing: got {sharing!r}, expected one of {SHARING}")
        self.n_zones, self.n_actions, self.sharing = n_zones, n_actions, sharing
        n = n_zones
        state = 3 * n_zones if state_dim is None else state_dim
        self.state_dim = state
        # a per-zone, per-action output bias: how DQN starts from "stay" in every variant,
        # the shared one included, whose one head cannot favour each zone's own stay index
        self.zone_bias = nn.Parameter(torch.zeros(n, n_actions)) if zone_bias else None
        if sharing == "centralised":
            self.body = mlp((state, *hidden, n * n_actions))
        elif sharing == "shared":
            self.body = mlp((state + n, *hidden, n_actions))
            self.register_buffer("identity", torch.eye(n))
        else:
            sizes = (state, *hidden, n_actions)
            layers: list[nn.Module] = []
            for i, (fan_in, fan_out) in enumerate(zip(sizes[:-1], sizes[1:], strict=True)):
                layers.append(_ZoneLinear(n, fan_in, fan_out))
                if i < len(sizes) - 2:
                    layers.append(nn.ReLU())
            self.body = nn.Sequential(*layers)

    def forward(self, states: torch.Tensor) -> torch.Tensor:
        outputs = self._outputs(states)
        return outputs if self.zone_bias is None else outputs + self.zone_bias

    def _outputs(self, states: torch.Tensor) -> torch.Tensor:
        batch, n = states.shape[0], self.n_zones
        if self.sharing == "centralised":
            return self.body(states).view(batch, n, self.n_actions)
        per_zone = states.unsqueeze(1).expand(batch, n, states.shape[1])
        if self.sharing == "shared":
            identity = self.identity.unsqueeze(0).expand(batch, n, n)
            return self.body(torch.cat([per_zone, identity], dim=2))
        return self.body(per_zone)


def masked(values: torch.Tensor, masks: torch.Tensor) -> torch.Tensor:
    """``values`` with disallowed actions set to -inf (masks are 0/1 of the same shape)."""
    return values.masked_fill(masks == 0, float("-inf"))
