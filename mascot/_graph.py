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

if TYPE_CHECKING:  # networkx loads when a topology is converted from or to it
    import networkx as nx

_THEOREM = "the graph has no directed spanning tree, which Theorem 1 requires"


def _is_index(x: object) -> bool:
    return isinstance(x, int | np.integer) and not isinstance(x, bool | np.bool_)


def _agents(agents: Sequence[int], limit: int = 10) -> str:
    """Formats 1-based agent numbers as `2, 4, 7`, truncating long lists."""
    head = ", ".join(str(int(a)) for a in agents[:limit])
    return head if len(agents) <= limit else f"{head}, ... ({len(agents)} agents in all)"


def _two_roots_message(roots: Sequence[int]) -> str:
    return (
        f"{_THEOREM}: agents {_agents(roots)} have no neighbour (in-degree 0); a directed "
        "spanning tree allows at most one. Give all but one of them an incoming edge."
    )


def _traverse(indptr: list[int], indices: list[int], start: int, seen: bytearray) -> list[int]:
    """Marks in `seen` and returns the vertices reachable from `start` not yet seen (0-based)."""
    if seen[start]:
        return []
    seen[start] = 1
    stack, found = [start], [start]
    while stack:
        v = stack.pop()
        for w in indices[indptr[v] : indptr[v + 1]]:
            if not seen[w]:
                seen[w] = 1
                stack.append(w)
                found.append(w)
    return found


def _strong_components(n: int, indptr: list[int], indices: list[int]) -> list[int]:
    """Tarjan's algorithm, iterative; returns the component label of every vertex."""
    index, low, comp = [-1] * n, [0] * n, [-1] * n
    on_stack, stack, counter, n_comp = bytearray(n), [], 0, 0
    for root in range(n):
        if index[root] != -1:
            continue
        index[root] = low[root] = counter
        counter += 1
        stack.append(root)
        on_stack[root] = 1
        work = [[root, indptr[root]]]
        while work:
            frame = work[-1]
            v, pos = frame
            if pos < indptr[v + 1]:
                frame[1] += 1
                w = indices[pos]
                if index[w] == -1:
                    index[w] = low[w] = counter
                    counter += 1
                    stack.append(w)
                    on_stack[w] = 1
                    work.append([w, indptr[w]])
                elif on_stack[w]:
                    low[v] = min(low[v], index[w])
                continue
            work.pop()
            if work:
                u = work[-1][0]
                low[u] = min(low[u], low[v])
            if low[v] == index[v]:
                while True:
                    w = stack.pop()
                    on_stack[w] = 0
                    comp[w] = n_comp
                    if w == v:
                        break
                n_comp += 1
    return comp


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

    Build one with [`Topology.from_edges`][], [`Topology.from_adjacency`][] or
    [`Topology.from_networkx`][]. The fields hold the edges 0-based, sorted by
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
        if not _is_index(n) or n < 1:
            raise TopologyError(f"n must be an integer >= 1 (the number of agents), got {n!r}")
        n = int(n)
        s, r = np.asarray(senders), np.asarray(receivers)
        try:
            w = np.asarray(weights, dtype=np.float64)
        except (TypeError, ValueError) as e:
            raise TopologyError(f"weights must be real numbers, got {weights!r}") from e
        for name, a in (("senders", s), ("receivers", r)):
            if a.size and a.dtype.kind not in "iu":
                raise TopologyError(f"{name} must hold integer agent indices, got dtype {a.dtype}")
        s, r = s.astype(np.int64).reshape(-1), r.astype(np.int64).reshape(-1)
        w = w.reshape(-1)
        if not (s.shape == r.shape == w.shape):
            raise TopologyError(
                "senders, receivers and weights must have one entry per edge, got lengths "
                f"{s.size}, {r.size} and {w.size}"
            )
        for name, a in (("senders", s), ("receivers", r)):
            bad = np.flatnonzero((a < 0) | (a >= n))
            if bad.size:
                k = int(bad[0])
                raise TopologyError(
                    f"{name}[{k}] = {int(a[k])} is not a 0-based agent index in 0..{n - 1} (n={n})"
                )
        loops = np.flatnonzero(s == r)
        if loops.size:
            a = int(s[loops[0]]) + 1
            raise TopologyError(
                f"edge {a} -> {a} is a self-loop: agent {a} would hear itself; the paper has "
                "a_ii = 0, so remove it"
            )
        bad = np.flatnonzero(~(np.isfinite(w) & (w > 0)))
        if bad.size:
            k = int(bad[0])
            raise TopologyError(
                f"edge {int(s[k]) + 1} -> {int(r[k]) + 1} has weight {float(w[k])!r}; every "
                "weight a_ij must be finite and > 0 (leave an edge out instead of weighting it 0)"
            )
        key = r * n + s
        order = np.argsort(key, kind="stable")
        key, s, r, w = key[order], s[order], r[order], w[order]
        dup = np.flatnonzero(key[1:] == key[:-1])
        if dup.size:
            pairs = sorted({(int(s[k]) + 1, int(r[k]) + 1) for k in dup})
            listed = ", ".join(f"{j} -> {i}" for j, i in pairs[:5])
            more = f" and {len(pairs) - 5} more" if len(pairs) > 5 else ""
            what = "edge" if len(pairs) == 1 else "edges"
            verb = "appears" if len(pairs) == 1 else "appear"
            raise TopologyError(
                f"duplicate {what}: {listed}{more} {verb} more than once; give each edge j -> i "
                "once (add the weights if one edge was meant)"
            )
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
        if isinstance(edges, np.ndarray) and edges.ndim == 2 and edges.shape[1] in (2, 3):
            idx = edges[:, :2]
            if idx.dtype.kind == "f" and np.all(np.isfinite(idx) & (idx == np.round(idx))):
                idx = idx.astype(np.int64)
            if idx.size and idx.dtype.kind not in "iu":
                raise TopologyError(
                    f"edges must name agents by integers 1..n, got an array of dtype {idx.dtype}"
                )
            s, r = idx[:, 0].astype(np.int64), idx[:, 1].astype(np.int64)
            given = edges[:, 2] if edges.shape[1] == 3 else None
        else:
            s_list, r_list, w_list = [], [], []
            for k, row in enumerate(edges):
                items = tuple(row) if isinstance(row, Sequence | np.ndarray) else ()
                if len(items) not in (2, 3):
                    raise TopologyError(
                        f"edges[{k}] = {row!r} is not a (j, i) pair or (j, i, w) triple"
                    )
                for x in items[:2]:
                    if not _is_index(x):
                        raise TopologyError(
                            f"edges[{k}] = {row!r} names agent {x!r}, which is not an integer; "
                            "agents are numbered 1..n"
                        )
                s_list.append(int(items[0]))
                r_list.append(int(items[1]))
                w_list.append(items[2] if len(items) == 3 else None)
            s, r = np.asarray(s_list, np.int64), np.asarray(r_list, np.int64)
            has_w = any(x is not None for x in w_list)
            given = [1.0 if x is None else x for x in w_list] if has_w else None
        if weights is not None:
            if given is not None:
                raise TopologyError("give weights either in (j, i, w) triples or as `weights`")
            if len(weights) != s.size:
                raise TopologyError(
                    f"weights has {len(weights)} entries but edges has {s.size}; give one each"
                )
            given = weights
        w = np.ones(s.size) if given is None else given
        if n is None:
            if s.size == 0:
                raise TopologyError("edges is empty, so n (the number of agents) must be given")
            n = int(max(s.max(), r.max()))
        if not _is_index(n) or n < 1:
            raise TopologyError(f"n must be an integer >= 1 (the number of agents), got {n!r}")
        out = (s < 1) | (s > n), (r < 1) | (r > n)
        bad = np.flatnonzero(out[0] | out[1])
        if bad.size:
            k = int(bad[0])
            a = int(s[k]) if out[0][k] else int(r[k])
            raise TopologyError(
                f"edge {int(s[k])} -> {int(r[k])} names agent {a}, but the agents are numbered "
                f"1..{n} (n={n})"
            )
        return cls(n, s - 1, r - 1, w)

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
        r, s = np.nonzero(A)
        return cls(A.shape[0], s, r, A[r, s])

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
        if all(_is_index(v) for v in nodes) and set(nodes) == set(range(1, len(nodes) + 1)):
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
    def from_dict(cls, data: Mapping[str, Any]) -> Topology:
        """Inverse of [`Topology.to_dict`][]: `{"n": n, "edges": [[j, i, w], ...]}`; `n` may be
        left out, and an edge may be a `[j, i]` pair with weight 1."""
        if not isinstance(data, Mapping):
            raise TopologyError(f"a topology dict must be a mapping, got {type(data).__name__}")
        unknown = sorted(set(data) - {"n", "edges"})
        if unknown:
            raise TopologyError(f"unknown topology keys {unknown}; valid keys are 'n' and 'edges'")
        if "edges" not in data:
            raise TopologyError("a topology dict needs the key 'edges' (a list of [j, i, w])")
        return cls.from_edges(list(data["edges"]), n=data.get("n"))

    @classmethod
    def paper_s1(cls) -> Topology:
        """Topology S1 of the paper's simulations (fixed in ALGORITHM.md §6, as the figure is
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
        return np.bincount(self.receivers, minlength=self.n) > 0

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
            raise TopologyError(_two_roots_message(roots))
        return "C2" if roots else "C1"

    # ----------------------------------------------------------------------------------------
    # Reachability and the spanning-tree condition

    def _out_lists(self) -> tuple[list[int], list[int]]:
        order = np.argsort(self.senders, kind="stable")
        indptr = np.concatenate([[0], np.cumsum(np.bincount(self.senders, minlength=self.n))])
        return indptr.tolist(), self.receivers[order].tolist()

    def _in_lists(self) -> tuple[list[int], list[int]]:
        indptr = np.concatenate([[0], np.cumsum(np.bincount(self.receivers, minlength=self.n))])
        return indptr.tolist(), self.senders.tolist()

    def _candidate_root(self) -> int | None:
        """A 0-based agent reaching all others, or None. O(n + e)."""
        roots = np.flatnonzero(~self._has_neighbour())
        if roots.size > 1:
            return None
        indptr, indices = self._out_lists()
        if roots.size == 1:
            candidate = int(roots[0])
        else:
            # The last start of a full traversal reaches all others if any agent does.
            seen, candidate = bytearray(self.n), 0
            for v in range(self.n):
                if not seen[v]:
                    candidate = v
                    _traverse(indptr, indices, v, seen)
        reached = _traverse(indptr, indices, candidate, bytearray(self.n))
        return candidate if len(reached) == self.n else None

    def reachable_from(self, agent: int) -> tuple[int, ...]:
        """The agents that `agent`'s output reaches along edges `j -> i`, directly or through
        others, including `agent` itself; sorted, 1-based."""
        if not _is_index(agent) or not 1 <= agent <= self.n:
            raise TopologyError(f"agent must be an integer in 1..{self.n}, got {agent!r}")
        indptr, indices = self._out_lists()
        found = _traverse(indptr, indices, int(agent) - 1, bytearray(self.n))
        return tuple(sorted(v + 1 for v in found))

    @property
    def has_spanning_tree(self) -> bool:
        """Whether the graph contains a directed spanning tree (some agent reaches all)."""
        return self._candidate_root() is not None

    @property
    def spanning_tree_roots(self) -> tuple[int, ...]:
        """The agents that reach all others (possible roots of a spanning tree), 1-based; empty
        if there is no spanning tree."""
        candidate = self._candidate_root()
        if candidate is None:
            return ()
        indptr, indices = self._in_lists()
        return tuple(
            sorted(v + 1 for v in _traverse(indptr, indices, candidate, bytearray(self.n)))
        )

    def check_spanning_tree(self) -> None:
        """Raises [`mascot.TopologyError`][] unless the graph has a directed spanning tree (the
        condition of Theorem 1). The message names what is wrong: the agents without a
        neighbour if there are two or more, otherwise the groups of agents that hear nobody
        outside their group and the agents the best candidate root does not reach."""
        roots = self.roots
        if len(roots) > 1:
            raise TopologyError(_two_roots_message(roots))
        if self._candidate_root() is not None:
            return
        # The source components of the condensation: groups that hear nobody outside.
        comp = np.asarray(_strong_components(self.n, *self._out_lists()))
        cs, cr = comp[self.senders], comp[self.receivers]
        is_source = np.ones(comp.max() + 1, bool)
        is_source[cr[cs != cr]] = False
        members: dict[int, list[int]] = {}
        for v in np.flatnonzero(is_source[comp]).tolist():
            members.setdefault(int(comp[v]), []).append(v + 1)
        source_groups = sorted(members.values())
        indptr, indices = self._out_lists()
        if roots:
            best = roots[0]
            why = "the only agent with no neighbour, so the only possible root"
            reach = _traverse(indptr, indices, best - 1, bytearray(self.n))
        else:
            # The best candidate reaches the most agents; trying 8 groups bounds the cost.
            why, best, reach = "best candidate root", 0, []
            for g in source_groups[:8]:
                found = _traverse(indptr, indices, g[0] - 1, bytearray(self.n))
                if len(found) > len(reach):
                    best, reach = g[0], found
        seen = np.zeros(self.n, bool)
        seen[reach] = True
        unreached = (np.flatnonzero(~seen) + 1).tolist()
        listed = ", ".join("{" + _agents(g) + "}" for g in source_groups[:5])
        if len(source_groups) > 5:
            listed += f", ... ({len(source_groups)} groups in all)"
        raise TopologyError(
            f"{_THEOREM}: no agent reaches all others. These {len(source_groups)} groups of agents "
            f"hear nobody outside their own group: {listed}. From agent {best} ({why}) agents "
            f"{_agents(unreached)} are unreachable. Add edges so that one group is heard, directly "
            "or through others, by every other group."
        )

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
