"""A graph network over the zones, after Gammelli et al. (2021), in plain torch.

Gammelli, Yang, Zhu, Rodrigues and Pavone, "Graph Neural Network Reinforcement Learning for
Autonomous Mobility-on-Demand Systems" (CDC 2021), rebalance an idle fleet with an
actor-critic whose actor and critic are graph convolutions over the zone graph: each zone (a
node) carries its own features, neighbours exchange messages, the actor outputs one Dirichlet
concentration per zone (the desired distribution of the idle fleet) and the critic pools the
nodes into one value. This module builds that network for `savmarl.policies.ppo`:

* **Graph.** Zone i is joined to its ``neighbours`` nearest zones by mean travel time (the
  action table's "nearest" rule, `savmarl.envs.planner.nearest_zones`), made symmetric, with a
  self-loop, normalised as Kipf and Welling's GCN does: ``D^-1/2 (A + I) D^-1/2``.
* **Node features.** The env's state vector is read as per-zone blocks followed by global
  entries: its first ``f * n`` entries, ``f = len(state) // n``, are f features of each of the
  n zones, feature by feature (the study's state is demand, fleet and free-parking shares, each
  an n-block); whatever follows (a clock, say) is global and given to every node.
* **Layers.** ``graph_layers`` convolutions ``H <- ReLU(A_hat H W + b)`` of width
  ``hidden[0]``; the last one's output beside the node's own features (a skip connection, as
  Gammelli et al.'s residual) goes through a per-node MLP over the rest of ``hidden`` to the
  node's outputs (the actor). The critic has the same layers with their own weights, then a
  mean over the nodes and an MLP to one value.
"""

from __future__ import annotations

import numpy as np
import torch
from torch import nn

from savmarl.envs.planner import nearest_zones
from savmarl.policies.networks import _mlp
from savmarl.scenario import Scenario


def zone_adjacency(scenario: Scenario, neighbours: int) -> np.ndarray:
    """(n, n) float32 ``D^-1/2 (A + I) D^-1/2`` of the nearest-zones graph, symmetric."""
    n = scenario.n_zones
    table = nearest_zones(scenario, min(neighbours + 1, n))  # itself first, then neighbours
    edges = np.zeros((n, n), bool)
    edges[np.repeat(np.arange(n), table.shape[1]), table.reshape(-1)] = True
    edges |= edges.T
    np.fill_diagonal(edges, True)
    inverse_root = 1.0 / np.sqrt(edges.sum(axis=1))
    return (inverse_root[:, None] * edges * inverse_root[None, :]).astype(np.float32)


def node_features(states: torch.Tensor, n_zones: int) -> torch.Tensor:
    """(B, n, f + g) per-zone features from (B, S) states; see the module docstring."""
    batch, size = states.shape
    per_zone = size // n_zones
    blocks = states[:, : per_zone * n_zones].reshape(batch, per_zone, n_zones).transpose(1, 2)
    extra = states[:, per_zone * n_zones :]
    if extra.shape[1] == 0:
        return blocks
    return torch.cat([blocks, extra.unsqueeze(1).expand(batch, n_zones, extra.shape[1])], dim=2)


class GraphConvolution(nn.Module):
    """One GCN layer: ``ReLU(A_hat H W + b)`` for a batch of node features (B, n, in)."""

    def __init__(self, fan_in: int, fan_out: int) -> None:
        super().__init__()
        self.linear = nn.Linear(fan_in, fan_out)

    def forward(self, features: torch.Tensor, adjacency: torch.Tensor) -> torch.Tensor:
        return torch.relu(torch.matmul(adjacency, self.linear(features)))


class GraphActorCritic(nn.Module):
    """Per-zone outputs (B, n, width) and values (B,) from states (B, S) by message passing."""

    def __init__(
        self,
        n_zones: int,
        state_dim: int,
        width: int,
        adjacency: np.ndarray,
        hidden: tuple[int, ...] = (120, 120),
        layers: int = 2,
    ) -> None:
        super().__init__()
        if adjacency.shape != (n_zones, n_zones):
            raise ValueError(f"adjacency of shape {adjacency.shape}, expected {(n_zones,) * 2}")
        self.n_zones, self.width = n_zones, width
        per_zone = state_dim // n_zones
        if per_zone < 1:
            raise ValueError(f"a state of {state_dim} entries has no feature per zone of {n_zones}")
        fan_in = per_zone + state_dim - per_zone * n_zones
        size = hidden[0]
        self.register_buffer("adjacency", torch.as_tensor(adjacency, dtype=torch.float32))

        def convolutions() -> nn.ModuleList:
            sizes = [fan_in] + [size] * layers
            return nn.ModuleList(
                GraphConvolution(a, b) for a, b in zip(sizes, sizes[1:], strict=False)
            )

        self.actor_layers = convolutions()
        self.actor_head = _mlp((size + fan_in, *hidden[1:], width))
        self.critic_layers = convolutions()
        self.critic_head = _mlp((size + fan_in, *hidden[1:], 1))

    def _propagate(self, layers: nn.ModuleList, features: torch.Tensor) -> torch.Tensor:
        """The last convolution's output beside the node's own features: a skip connection
        (Gammelli et al. add theirs), without which averaging over a dense neighbourhood
        would make the zones indistinguishable."""
        hidden = features
        for layer in layers:
            hidden = layer(hidden, self.adjacency)
        return torch.cat([hidden, features], dim=2)

    def forward(self, states: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        features = node_features(states, self.n_zones)
        outputs = self.actor_head(self._propagate(self.actor_layers, features))
        pooled = self._propagate(self.critic_layers, features).mean(dim=1)
        return outputs, self.critic_head(pooled).squeeze(1)

    def policy_outputs(self, states: torch.Tensor) -> torch.Tensor:
        """The actor's (B, n, width) alone: acting needs no value."""
        features = node_features(states, self.n_zones)
        return self.actor_head(self._propagate(self.actor_layers, features))

    def output_layers(self) -> list[nn.Linear]:
        """The actor's last linear layer (scaled down at initialisation)."""
        return [m for m in self.actor_head if isinstance(m, nn.Linear)][-1:]
