"""Graph networks with edge features for the bi-level rebalancing learners (A2C and SAC).

After Gammelli et al. (2021, 2023) and RL4AMOD: the learner does not pick vehicle moves; its
actor gives a desired distribution of the idle fleet over the zones, a Dirichlet with one
concentration per zone, and the env's ``rebalance`` decision carries it out by a min-cost flow
(`savmarl.envs.decisions.RebalanceFlow`). This module holds what `savmarl.policies.a2c` and
`savmarl.policies.sac` share:

* **The graph.** The allowed-move graph of the env's action table: zone i and zone j are
  neighbours where either may send vehicles to the other (`move_graph`). An action table of
  width A holds each zone's A nearest zones by mean travel time (or every zone, A = n, under
  ``actions="all"``), so the scenario and A fix the moves, whichever kind the table is.
* **Edge features.** Each directed edge j -> i carries the mean travel time from j to i and
  the distance, each divided by its largest value over all zone pairs (`edge_features`).
* **Message passing.** Node features come from the state as in `savmarl.policies.graph`
  (`node_features`: per-zone blocks, then globals given to every node). A linear layer embeds
  them; each of ``layers`` rounds computes a message ``m_ij = ReLU(W [h_j, e_ij] + b)`` from
  every neighbour j of i, averages the messages over i's neighbours, and updates ``h_i <-
  ReLU(U [h_i, mean_j m_ij] + c)``: the node's own state is a skip beside the messages. The
  output is the last ``h_i`` beside the node's raw features (`EdgeGraphEncoder`).
* **Actor.** One Dirichlet concentration per zone, softplus plus a floor
  (`savmarl.policies.ppo.concentrations`). ``sharing="centralised"`` (the field's form): a
  zone's head reads its embedding and the mean of every zone's (a global readout).
  ``sharing="shared"`` (zones as agents sharing parameters): a zone's head reads its own
  embedding only, so its concentration depends on its own node and the neighbourhood that
  ``layers`` rounds of messages reach (decentralised execution); each zone may draw its own
  Gamma(concentration) amount, and the env's normalisation of the amounts is the Dirichlet
  draw. The critics always see the whole graph (centralised training).
* **Critics.** A state value V(s) (A2C) and a state-action value Q(s, a) (SAC): the same
  encoder with its own weights, the action's share of each zone (times n, so that the uniform
  shares read 1) as one more node feature for Q, a mean over the nodes and an MLP to one value.

``hidden[0]`` is the width of every embedding and message; the rest of ``hidden`` are the
heads' hidden layers. Plain torch on dense tensors: the edges are a list, the mean over
neighbours a fixed (n, E) matrix product, which is deterministic on every device.
"""

from __future__ import annotations

import numpy as np
import torch
from torch import nn

from savmarl.envs.decisions import decision_mode
from savmarl.envs.planner import action_table
from savmarl.errors import ConfigError
from savmarl.policies.config import LearnerConfig
from savmarl.policies.graph import node_features
from savmarl.policies.learning import TorchLearner
from savmarl.policies.networks import mlp
from savmarl.policies.ppo import (
    INITIAL_CONCENTRATION,
    MIN_CONCENTRATION,
    concentrations,
    sample_dirichlet,
)
from savmarl.scenario import Scenario

EDGE_FEATURES = 2
"""Per edge: travel time and distance, each over its largest value."""


# ---------------------------------------------------------------- the graph
def move_graph(table: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(senders, receivers) int64 of the allowed-move graph of action table ``table`` (n, A):
    both directions of every move ``i -> table[i, a]`` (a zone itself excluded), each once,
    sorted by receiver then sender."""
    n = table.shape[0]
    pairs = {(i, int(j)) for i in range(n) for j in table[i] if int(j) != i}
    pairs |= {(j, i) for i, j in pairs}
    ordered = sorted(pairs, key=lambda pair: (pair[1], pair[0]))
    senders = np.array([s for s, _ in ordered], np.int64)
    receivers = np.array([r for _, r in ordered], np.int64)
    return senders, receivers


def scenario_move_graph(scenario: Scenario, n_actions: int) -> tuple[np.ndarray, np.ndarray]:
    """The allowed-move graph of an env on ``scenario`` whose action table is ``n_actions``
    wide: each zone's ``n_actions`` nearest zones (every zone when it is n, as under
    ``actions="all"``), the table the env builds."""
    return move_graph(action_table(scenario, "nearest", int(n_actions)))


def edge_features(scenario: Scenario, senders: np.ndarray, receivers: np.ndarray) -> np.ndarray:
    """(E, 2) float32: each edge's mean travel time (sender to receiver) and distance, over
    their largest values among all zone pairs (0 where a city has none above 0)."""
    travel = scenario.travel_time_min.mean(axis=0)
    distance = np.asarray(scenario.distance_km, dtype=np.float64)
    columns = []
    for matrix in (travel, distance):
        top = float(matrix.max())
        scaled = matrix / top if top > 0 else np.zeros_like(matrix)
        columns.append(scaled[senders, receivers])
    return np.stack(columns, axis=1).astype(np.float32).reshape(len(senders), EDGE_FEATURES)


def mean_matrix(n_zones: int, receivers: np.ndarray) -> np.ndarray:
    """(n, E) float32: row i averages the edges that end at zone i (a row of zeros for a zone
    without neighbours)."""
    matrix = np.zeros((n_zones, len(receivers)), np.float32)
    matrix[receivers, np.arange(len(receivers))] = 1.0
    degree = matrix.sum(axis=1, keepdims=True)
    return matrix / np.where(degree > 0, degree, 1.0)


# ---------------------------------------------------------------- layers
class EdgeMessagePassing(nn.Module):
    """One round: ``h_i <- ReLU(U [h_i, mean_j ReLU(W [h_j, e_ij] + b)] + c)``."""

    def __init__(self, width: int, edge_dim: int = EDGE_FEATURES) -> None:
        super().__init__()
        self.message = nn.Linear(width + edge_dim, width)
        self.update = nn.Linear(2 * width, width)

    def forward(
        self,
        hidden: torch.Tensor,
        senders: torch.Tensor,
        edges: torch.Tensor,
        average: torch.Tensor,
    ) -> torch.Tensor:
        """``hidden`` (B, n, W), ``senders`` (E,), ``edges`` (E, d), ``average`` (n, E)."""
        # W [h_j, e_ij] + b as W_h h_j + b (once per node) plus W_e e_ij (once per edge, the
        # same for the whole batch): the same layer, without an (B, E, W + d) input
        width = hidden.shape[2]
        weight = self.message.weight
        per_node = torch.nn.functional.linear(hidden, weight[:, :width], self.message.bias)
        per_edge = torch.nn.functional.linear(edges, weight[:, width:])
        messages = torch.relu(per_node[:, senders] + per_edge)  # (B, E, W): edges j -> i
        pooled = torch.matmul(average, messages)  # (B, n, W): the mean over i's neighbours
        return torch.relu(self.update(torch.cat([hidden, pooled], dim=2)))


class EdgeGraphEncoder(nn.Module):
    """Node embeddings (B, n, W + f) from node features (B, n, f): an embedding, ``layers``
    rounds of `EdgeMessagePassing`, and the raw features beside the result (a skip)."""

    def __init__(self, fan_in: int, width: int, layers: int) -> None:
        super().__init__()
        self.embed = nn.Linear(fan_in, width)
        self.rounds = nn.ModuleList(EdgeMessagePassing(width) for _ in range(layers))
        self.out_width = width + fan_in

    def forward(
        self,
        features: torch.Tensor,
        senders: torch.Tensor,
        edges: torch.Tensor,
        average: torch.Tensor,
    ) -> torch.Tensor:
        hidden = torch.relu(self.embed(features))
        for layer in self.rounds:
            hidden = layer(hidden, senders, edges, average)
        return torch.cat([hidden, features], dim=2)


class GraphBase(nn.Module):
    """The graph's tensors as buffers (they move with the module and stay out of the weights a
    checkpoint compares) and the node features of a batch of states."""

    def __init__(
        self, n_zones: int, state_dim: int, graph: tuple[np.ndarray, np.ndarray, np.ndarray]
    ) -> None:
        super().__init__()
        senders, receivers, edges = graph
        if len(senders) != len(receivers) or edges.shape != (len(senders), EDGE_FEATURES):
            raise ValueError(f"a graph of {len(senders)} senders, {len(receivers)} receivers "
                             f"and edge features of shape {edges.shape}")  # fmt: skip
        per_zone = state_dim // n_zones
        if per_zone < 1:
            raise ValueError(f"a state of {state_dim} entries has no feature per zone of {n_zones}")
        self.n_zones = n_zones
        self.fan_in = per_zone + state_dim - per_zone * n_zones
        self.register_buffer("senders", torch.as_tensor(senders, dtype=torch.int64), False)
        self.register_buffer("edges", torch.as_tensor(edges, dtype=torch.float32), False)
        average = mean_matrix(n_zones, np.asarray(receivers))
        self.register_buffer("average", torch.as_tensor(average), False)

    def features(self, states: torch.Tensor) -> torch.Tensor:
        return node_features(states, self.n_zones)

    def encode(self, encoder: EdgeGraphEncoder, features: torch.Tensor) -> torch.Tensor:
        return encoder(features, self.senders, self.edges, self.average)


class GraphActor(GraphBase):
    """(B, n) concentration outputs (before the softplus) from states (B, S); see the module
    docstring for the two views."""

    def __init__(
        self,
        n_zones: int,
        state_dim: int,
        graph: tuple[np.ndarray, np.ndarray, np.ndarray],
        sharing: str,
        hidden: tuple[int, ...],
        layers: int,
    ) -> None:
        super().__init__(n_zones, state_dim, graph)
        if sharing not in ("centralised", "shared"):  # one set of weights for every zone
            raise ValueError(f"sharing {sharing!r}, expected 'centralised' or 'shared'")
        self.readout = sharing == "centralised"
        """Whether every zone's head reads the mean of all embeddings (centralised)."""
        self.encoder = EdgeGraphEncoder(self.fan_in, hidden[0], layers)
        width = self.encoder.out_width * (2 if self.readout else 1)
        self.head = mlp((width, *hidden[1:], 1))

    def forward(self, states: torch.Tensor) -> torch.Tensor:
        nodes = self.encode(self.encoder, self.features(states))
        if self.readout:
            pooled = nodes.mean(dim=1, keepdim=True).expand_as(nodes)
            nodes = torch.cat([nodes, pooled], dim=2)
        return self.head(nodes).squeeze(2)

    def output_layer(self) -> nn.Linear:
        """The head's last layer (scaled down at initialisation)."""
        return [m for m in self.head if isinstance(m, nn.Linear)][-1]


class GraphCritic(GraphBase):
    """(B,) values from states (B, S), or, with ``action_input``, from states and the
    action's shares (B, n): V(s) or Q(s, a), pooled by the mean over the nodes."""

    def __init__(
        self,
        n_zones: int,
        state_dim: int,
        graph: tuple[np.ndarray, np.ndarray, np.ndarray],
        hidden: tuple[int, ...],
        layers: int,
        action_input: bool = False,
    ) -> None:
        super().__init__(n_zones, state_dim, graph)
        self.action_input = action_input
        self.encoder = EdgeGraphEncoder(self.fan_in + int(action_input), hidden[0], layers)
        self.head = mlp((self.encoder.out_width, *hidden[1:], 1))

    def forward(self, states: torch.Tensor, shares: torch.Tensor | None = None) -> torch.Tensor:
        features = self.features(states)
        if self.action_input:
            if shares is None:
                raise ValueError("a Q critic needs the action's shares")
            # times n: the uniform shares read 1 whatever the city's size
            scaled = (shares.to(features.dtype) * self.n_zones).unsqueeze(2)
            features = torch.cat([features, scaled], dim=2)
        nodes = self.encode(self.encoder, features)
        return self.head(nodes.mean(dim=1)).squeeze(1)


def graph_tensors(scenario: Scenario, n_actions: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(senders, receivers, edge features) of an env's allowed-move graph."""
    senders, receivers = scenario_move_graph(scenario, n_actions)
    return senders, receivers, edge_features(scenario, senders, receivers)


# ---------------------------------------------------------------- the learners' common part
def inverse_softplus(value: float) -> float:
    """The output whose softplus plus the floor is the concentration ``value``."""
    return float(np.log(np.expm1(value - MIN_CONCENTRATION)))


def dirichlet_shares(alpha: torch.Tensor) -> torch.Tensor:
    """The Dirichlet's mean, ``alpha / sum(alpha)``, along the last axis."""
    return alpha / alpha.sum(dim=-1, keepdim=True)


class GraphDirichletLearner(TorchLearner):
    """What A2C and SAC share: a `GraphActor` whose concentrations are the idle fleet's desired
    Dirichlet (the ``rebalance`` decision's (n,) shares), sampled with the learner's generator
    in `act` and taken at their mean in `greedy`, and a state dict that checks its sizes.

    The Dirichlet's mean, not its mode: the mode exists only where every concentration
    exceeds 1, and the mean is what the sampled policy gives on average.
    """

    checked_sizes = ("state_dim", "decision")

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
        mode = decision_mode(decision)
        if not mode.simplex_over_zones:
            raise ConfigError("decision", decision, "a desired distribution over the zones")
        super().__init__(n_zones, n_actions, config, state_dim)
        self.decision = decision
        self.graph = graph
        self._entropy: torch.Tensor | None = None
        actor = self.seeded(
            lambda: GraphActor(
                n_zones, self.state_dim, graph, config.sharing, config.hidden, config.graph_layers
            )
        )
        # a small last layer starts every zone at the same concentration: near the uniform
        # shares, spread enough to explore
        with torch.no_grad():
            actor.output_layer().weight.mul_(0.01)
            actor.output_layer().bias.fill_(inverse_softplus(INITIAL_CONCENTRATION))
        self.set_network(actor)

    @classmethod
    def build(
        cls, n_zones: int, n_actions: int, config: LearnerConfig, *, state_dim: int | None,
        stay: np.ndarray | None, decision: str, scenario: Scenario | None,
    ) -> GraphDirichletLearner:  # fmt: skip
        """A learner over ``scenario``'s allowed-move graph for an action table ``n_actions``
        wide (`savmarl.policies.factory.make_learner`)."""
        if state_dim is None:
            raise ConfigError("state_dim", None, "the length of the env's state")
        if scenario is None:
            raise ConfigError("scenario", None, "the scenario whose zone graph the learner uses")
        if scenario.n_zones != n_zones:
            raise ConfigError("scenario", scenario.name, f"a scenario of {n_zones} zones")
        graph = graph_tensors(scenario, n_actions)
        return cls(n_zones, n_actions, config, state_dim=state_dim, graph=graph, decision=decision)

    # --- acting
    def alphas(self, states: torch.Tensor) -> torch.Tensor:
        """(B, n) float64 concentrations of a batch of states."""
        return concentrations(self.network(states))

    def _alpha_of(self, state: np.ndarray) -> np.ndarray:
        with torch.no_grad():
            return self.alphas(self._tensor(state[None]))[0].cpu().numpy()

    def act(self, state: np.ndarray, mask: np.ndarray) -> np.ndarray:
        """Desired shares drawn from the Dirichlet with the learner's generator: each zone a
        Gamma(concentration) amount, normalised."""
        alpha = self._alpha_of(state)[None]
        return sample_dirichlet(alpha, np.ones_like(alpha, np.int8), self.rng)[0]

    def greedy(self, state: np.ndarray, mask: np.ndarray) -> np.ndarray:
        """The Dirichlet's mean: no draw from the generator."""
        alpha = self._alpha_of(state)
        return alpha / alpha.sum()

    @property
    def last_entropy(self) -> float:
        """The last update's mean Dirichlet entropy (nan before the first update)."""
        return float("nan") if self._entropy is None else float(self._entropy)
