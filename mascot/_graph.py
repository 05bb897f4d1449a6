"""The communication graph of the network (paper Section II, Assumption on the graph, Theorem 1).

Agents are numbered `1..n` in every public method and in every error message. `a_ij > 0` means
that agent `i` receives agent `j`'s output; that is the edge `j -> i`, read "`i` hears `j`".
`d_i = sum_j a_ij` is the in-degree and `L = D - A` the Laplacian.
"""

from __future__ import annotations

import functools
from collections.abc import Hashable, Mapping, Sequence
from typing import TYPE_CHECKING, Any, Literal, final

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float, Int, Shaped

from ._errors import MascotError, TopologyError
from ._graph_dict import adjacency_edges, read_graph_table
from ._graph_edges import checked_fields, edges_from_list
from ._graph_generators import (
    complete_edges,
    is_index,
    path_edges,
    random_edges,
    ring_edges,
    star_edges,
)
from ._graph_reach import (
    candidate_root,
    has_neighbour,
    reachable,
    spanning_tree_problem,
    spanning_tree_roots,
    two_roots_message,
)

if TYPE_CHECKING:  # networkx loads when a topology is converted from or to it
    import networkx as nx


@functools.partial(jax.jit, static_argnames="n")
def _neighbour_sum(
    weights: Float[Array, " e"],
    senders: Int[Array, " e"],
    receivers: Int[Array, " e"],
    y: Shaped[Array, " n *rest"],
    n: int,
) -> Shaped[Array, " n *rest"]:
    w = weights.astype(y.dtype).reshape((-1,) + (1,) * (y.ndim - 1))
    return jax.ops.segment_sum(w * y[senders], receivers, num_segments=n, indices_are_sorted=True)


@final
class Topology(eqx.Module):
    """A weighted directed communication graph over agents `1..n` (paper Section II).

    Build one with [`Topology.from_edges`][], [`Topology.from_adjacency`][],
    [`Topology.from_networkx`][] or [`Topology.from_dict`][], as a standard graph
    ([`Topology.path`][], [`Topology.ring`][], [`Topology.star`][], [`Topology.complete`][]), a
    random one ([`Topology.random`][]) or a graph of the paper ([`Topology.paper_s1`][],
    [`Topology.paper_s2`][]). The fields hold the edges 0-based, sorted by
    (receiver, sender), as read-only NumPy arrays: edge `k` is `senders[k] -> receivers[k]`
    with weight `weights[k] = a_ij > 0`.

    Construction validates the edges but does not require a spanning tree; call
    [`Topology.check_spanning_tree`][] for the condition of Theorem 1.
    """

    n: int = eqx.field(static=True)
    senders: Int[np.ndarray, " e"]
    receivers: Int[np.ndarray, " e"]
    weights: Float[np.ndarray, " e"]

    def __init__(self, n: int, senders: ArrayLike, receivers: ArrayLike, weights: ArrayLike):
        """**Arguments:** `n` agents and three equally long 1-D arrays holding the edges
        `senders[k] -> receivers[k]` with **0-based** agent indices and weights `weights[k]`,
        in any order. This is the low-level form (the fields); error messages still number
        agents from 1, like the rest of the API. Most code wants [`Topology.from_edges`][].
        """
        n, s, r, w = checked_fields(n, senders, receivers, weights)
        for a in (s, r, w):
            a.setflags(write=False)
        self.n, self.senders, self.receivers, self.weights = n, s, r, w

    # ----------------------------------------------------------------------------------------
    # Constructors

    @classmethod
    def from_edges(
        cls,
        edges: Sequence[Sequence[Any]] | np.ndarray,
        n: int | None = None,
        weights: Sequence[float] | np.ndarray | None = None,
    ) -> Topology:
        """Builds a topology from 1-based edges.

        **Arguments:**

        - `edges`: `(j, i)` pairs or `(j, i, w)` triples (they may be mixed); each means that
          agent `i` hears agent `j`, with weight `a_ij = w` (default 1). An `(e, 2)` or `(e, 3)`
          array works too; there, index columns of a float array must hold whole numbers.
        - `n`: the number of agents; default: the largest agent index in `edges`.
        - `weights`: one weight per edge, for edges given as pairs.
        """
        return cls(*edges_from_list(edges, n, weights))

    @classmethod
    def from_adjacency(cls, A: Float[ArrayLike, "n n"]) -> Topology:
        """Builds a topology from the adjacency matrix, `A[i-1, j-1] = a_ij` (row = receiver).
        Zero entries are absent edges."""
        try:
            A = np.asarray(A, dtype=np.float64)
        except (TypeError, ValueError) as e:
            raise TopologyError(f"A must be a real square matrix, got {A!r}") from e
        if A.ndim != 2 or A.shape[0] != A.shape[1] or A.shape[0] < 1:
            raise TopologyError(f"A must be a square n x n matrix with n >= 1, got shape {A.shape}")
        for test, what in ((~np.isfinite(A), "is not finite"), (A < 0, "is negative")):
            if test.any():
                i, j = (int(x) for x in np.argwhere(test)[0])
                raise TopologyError(
                    f"A[{i}, {j}] = {float(A[i, j])!r} {what}; A[i-1, j-1] = a_ij, the weight "
                    "with which agent i hears agent j, must be finite and >= 0 (0 = no edge)"
                )
        diag = np.flatnonzero(np.diagonal(A))
        if diag.size:
            k = int(diag[0])
            raise TopologyError(
                f"A[{k}, {k}] = {float(A[k, k])!r} would make agent {k + 1} hear itself; the "
                "diagonal of A must be zero"
            )
        return cls(*adjacency_edges(A))

    @classmethod
    def from_networkx(cls, G: nx.DiGraph, weight: str = "weight") -> Topology:
        """Builds a topology from a NetworkX `DiGraph` whose edge `(u, v)` means `v` hears `u`,
        with weight `G.edges[u, v][weight]` (default 1).

        If the nodes are exactly the integers `1..n` they are the agents; otherwise the nodes
        (any sortable hashables) are numbered `1..n` in sorted order: agent `k` is
        `sorted(G.nodes)[k - 1]`.
        """
        import networkx as nx

        if not isinstance(G, nx.DiGraph) or G.is_multigraph():
            raise TopologyError(
                f"G must be a networkx.DiGraph (not a multigraph), got {type(G).__name__}; for an "
                "undirected graph pass G.to_directed()"
            )
        nodes: list[Hashable] = list(G.nodes)
        if not nodes:
            raise TopologyError("G has no nodes; a topology needs n >= 1 agents")
        if all(is_index(v) for v in nodes) and set(nodes) == set(range(1, len(nodes) + 1)):
            number = {v: int(v) for v in nodes}
        else:
            try:
                number = {v: k + 1 for k, v in enumerate(sorted(nodes))}  # type: ignore[type-var]
            except TypeError as e:
                raise TopologyError(
                    "the nodes of G are not the integers 1..n and cannot be sorted to number "
                    f"them, got {nodes[:5]!r}; relabel them first"
                ) from e
        edges = [(number[u], number[v], d.get(weight, 1.0)) for u, v, d in G.edges(data=True)]
        if edges:
            return cls.from_edges(edges, n=len(nodes))
        return cls(len(nodes), [], [], [])

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], *, seed: int | None = None) -> Topology:
        """Builds a topology from a `[graph]` table of a scenario file (`docs/scenario.md`);
        the inverse of [`Topology.to_dict`][].

        **Arguments:**

        - `data`: exactly one of `edges` (`[[j, i], [j, i, w], ...]`, 1-based, weight 1 by
          default), `adjacency` (`A[i-1][j-1] = a_ij`) or `generator` (`"path"`, `"ring"`,
          `"star"` with `centre`, `"complete"`, each with `weight`; `"random"` with
          `mean_in_degree`, `rooted`, `seed`, `weight_range`), and `n` where needed.
        - `seed`: the random generator's seed when `data` gives none.

        A bad value raises [`mascot.TopologyError`][] whose message starts with its key path
        in `data`, e.g. `edges[3]: [2, 2] is a self-loop ...`.
        """
        return cls(*read_graph_table(data, seed=seed))

    @classmethod
    def path(cls, n: int) -> Topology:
        """The path `1 -> 2 -> ... -> n`: agent `k + 1` hears agent `k`. Agent 1 is the root
        (case C2)."""
        return cls(*path_edges(n))

    @classmethod
    def ring(cls, n: int) -> Topology:
        """The directed ring `1 -> 2 -> ... -> n -> 1`; strongly connected (case C1). Needs
        `n >= 2`."""
        return cls(*ring_edges(n))

    @classmethod
    def star(cls, n: int, centre: int = 1) -> Topology:
        """Agent `centre` broadcasts to all others and hears nobody, so it is the root
        (case C2)."""
        return cls(*star_edges(n, centre))

    @classmethod
    def complete(cls, n: int) -> Topology:
        """Every agent hears every other agent (`n (n - 1)` edges; case C1 for `n >= 2`)."""
        return cls(*complete_edges(n))

    @classmethod
    def random(
        cls,
        n: int,
        mean_in_degree: float,
        *,
        rooted: bool = False,
        seed: int | np.random.Generator = 0,
        weight_range: tuple[float, float] = (1.0, 1.0),
    ) -> Topology:
        """A random digraph that always contains a directed spanning tree (Theorem 1).

        A random permutation orders the agents; each agent after the first hears a uniformly
        chosen earlier one (a random recursive tree, depth `O(log n)`). Then distinct random
        edges `j -> i` (no self-loops) are added until there are exactly
        `round(mean_in_degree * n)` edges. Time and memory are `O(n * mean_in_degree)`.

        **Arguments:**

        - `n`: the number of agents, `>= 1` (`n = 1` needs `rooted=True`).
        - `mean_in_degree`: the mean number of neighbours per agent, at least what the tree
          gives (`1`, or `(n - 1) / n` if rooted) and at most `n - 1` (`(n - 1)^2 / n` if
          rooted).
        - `rooted`: whether the first agent of the permutation hears nobody (case C2);
          otherwise it hears at least one agent (case C1).
        - `seed`: passed to `numpy.random.default_rng`; equal seeds give equal graphs.
        - `weight_range`: `(low, high)` with `0 < low <= high`, finite; weights are uniform in
          it.
        """
        return cls(
            *random_edges(n, mean_in_degree, rooted=rooted, seed=seed, weight_range=weight_range)
        )

    @classmethod
    def paper_s1(cls) -> Topology:
        """Topology S1 of the paper's simulations (fixed in docs/algorithm.md §6, as the figure is
        missing): `1->2, 2->1, 2->3, 3->4, 4->5, 1->5`; every agent has a neighbour (case C1)."""
        return cls.from_edges([(1, 2), (2, 1), (2, 3), (3, 4), (4, 5), (1, 5)])

    @classmethod
    def paper_s2(cls) -> Topology:
        """Topology S2 of the paper's simulations: `1->2, 2->3, 3->4, 4->5, 1->5`; agent 1 hears
        nobody (case C2)."""
        return cls.from_edges([(1, 2), (2, 3), (3, 4), (4, 5), (1, 5)])

    # ----------------------------------------------------------------------------------------
    # Matrices and agent sets

    @property
    def num_edges(self) -> int:
        """The number of edges `e`."""
        return int(self.senders.shape[0])

    @property
    def adjacency(self) -> Float[np.ndarray, "n n"]:
        """The dense adjacency matrix `A`, `A[i-1, j-1] = a_ij`."""
        A = np.zeros((self.n, self.n))
        A[self.receivers, self.senders] = self.weights
        return A

    @property
    def in_degree(self) -> Float[np.ndarray, " n"]:
        """The weighted in-degrees `d_i = sum_j a_ij`."""
        return np.bincount(self.receivers, weights=self.weights, minlength=self.n).astype(float)

    @property
    def laplacian(self) -> Float[np.ndarray, "n n"]:
        """The Laplacian `L = D - A`."""
        return np.diag(self.in_degree) - self.adjacency

    def _has_neighbour(self) -> np.ndarray:
        return has_neighbour(self.n, self.receivers)

    @property
    def roots(self) -> tuple[int, ...]:
        """The agents with no neighbour (`d_i = 0`), 1-based."""
        return tuple(int(k) + 1 for k in np.flatnonzero(~self._has_neighbour()))

    @property
    def V1(self) -> tuple[int, ...]:
        """`V1 = {i : d_i != 0}`, the agents that run the generator (2), 1-based."""
        return tuple(int(k) + 1 for k in np.flatnonzero(self._has_neighbour()))

    @property
    def V2(self) -> tuple[int, ...]:
        """`V2 = {i : d_i = 0}`, the root if there is one, 1-based."""
        return self.roots

    @property
    def case(self) -> Literal["C1", "C2"]:
        """`"C1"` if every agent has a neighbour, `"C2"` if exactly one agent (the root) has none.
        This counts roots only; [`Topology.check_spanning_tree`][] checks all of Theorem 1."""
        roots = self.roots
        if len(roots) > 1:
            raise TopologyError(two_roots_message(roots))
        return "C2" if roots else "C1"

    # ----------------------------------------------------------------------------------------
    # Reachability and the spanning-tree condition

    def reachable_from(self, agent: int) -> tuple[int, ...]:
        """The agents that `agent`'s output reaches along edges `j -> i`, directly or through
        others, including `agent` itself; sorted, 1-based."""
        if not is_index(agent) or not 1 <= agent <= self.n:
            raise TopologyError(f"agent must be an integer in 1..{self.n}, got {agent!r}")
        found = reachable(self.n, self.senders, self.receivers, int(agent) - 1)
        return tuple(sorted(v + 1 for v in found))

    @property
    def has_spanning_tree(self) -> bool:
        """Whether the graph contains a directed spanning tree (some agent reaches all)."""
        return candidate_root(self.n, self.senders, self.receivers) is not None

    @property
    def spanning_tree_roots(self) -> tuple[int, ...]:
        """The agents that reach all others (possible roots of a spanning tree), 1-based; empty
        if there is no spanning tree."""
        return spanning_tree_roots(self.n, self.senders, self.receivers)

    def check_spanning_tree(self) -> None:
        """Raises [`mascot.TopologyError`][] unless the graph has a directed spanning tree (the
        condition of Theorem 1). The message names what is wrong: the agents without a
        neighbour if there are two or more, otherwise the groups of agents that hear nobody
        outside their group and the agents the best candidate root does not reach."""
        problem = spanning_tree_problem(self.n, self.senders, self.receivers)
        if problem is not None:
            raise TopologyError(problem)

    # ----------------------------------------------------------------------------------------
    # Neighbour information

    def neighbour_sum(self, y: Shaped[ArrayLike, " n *rest"]) -> Shaped[Array, " n *rest"]:
        """`s_i = sum_j a_ij y_j` for every agent (the only neighbour information an agent
        uses, paper eq. (2)), as a sparse sum over the edges; jit- and grad-compatible, also
        when the topology itself is traced.

        **Arguments:** `y` of shape `(n,)` or `(n, ...)`, agents on the leading axis.
        **Returns:** an array of the same shape, in `y`'s floating dtype.
        """
        y = jnp.asarray(y)
        if y.ndim == 0 or y.shape[0] != self.n:
            raise MascotError(
                f"y must have shape (n, ...) with n = {self.n} agents on the leading axis, "
                f"got shape {y.shape}"
            )
        if not jnp.issubdtype(y.dtype, jnp.inexact):
            y = y.astype(jnp.result_type(float))
        return _neighbour_sum(self.weights, self.senders, self.receivers, y, self.n)

    # ----------------------------------------------------------------------------------------
    # Conversion

    def edges(self) -> list[tuple[int, int, float]]:
        """The edges as 1-based `(j, i, a_ij)` triples, sorted by (receiver, sender)."""
        return [
            (j + 1, i + 1, w)
            for j, i, w in zip(
                self.senders.tolist(), self.receivers.tolist(), self.weights.tolist(), strict=True
            )
        ]

    def to_networkx(self) -> nx.DiGraph:
        """A `networkx.DiGraph` on nodes `1..n` with edge `(j, i, weight=a_ij)` for `j -> i`."""
        import networkx as nx

        G = nx.DiGraph()
        G.add_nodes_from(range(1, self.n + 1))
        G.add_weighted_edges_from(self.edges())
        return G

    def to_dict(self) -> dict[str, Any]:
        """`{"n": n, "edges": [[j, i, a_ij], ...]}`, plain Python types (JSON/TOML-ready)."""
        return {"n": self.n, "edges": [list(e) for e in self.edges()]}

    def __hash__(self) -> int:
        arrays = (self.senders, self.receivers, self.weights)
        return hash((self.n, *(np.asarray(a).tobytes() for a in arrays)))

    def __repr__(self) -> str:
        if self.num_edges > 8:
            n_roots = int(np.sum(~self._has_neighbour()))
            return f"Topology(n={self.n}, {self.num_edges} edges, {n_roots} root(s))"
        unit = bool(np.all(self.weights == 1.0))
        shown = [f"{j}->{i}" + ("" if unit else f" ({w:g})") for j, i, w in self.edges()]
        return f"Topology(n={self.n}, edges=[{', '.join(shown)}])"
