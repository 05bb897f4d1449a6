"""Reachability in a communication graph and the spanning-tree condition of Theorem 1.

The functions take a graph as the fields of a `Topology`: `n` agents and the edges
`senders[k] -> receivers[k]`, 0-based, sorted by (receiver, sender). They run in `O(n + e)`
with plain Python lists, without building anything of size `n x n`.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

_THEOREM = "the graph has no directed spanning tree, which Theorem 1 requires"


def agents_text(agents: Sequence[int], limit: int = 10) -> str:
    """Formats 1-based agent numbers as `2, 4, 7`, truncating long lists."""
    head = ", ".join(str(int(a)) for a in agents[:limit])
    return head if len(agents) <= limit else f"{head}, ... ({len(agents)} agents in all)"


def two_roots_message(roots: Sequence[int]) -> str:
    """Why a graph whose agents `roots` (1-based) hear nobody has no spanning tree."""
    return (
        f"{_THEOREM}: agents {agents_text(roots)} have no neighbour (in-degree 0); a directed "
        "spanning tree allows at most one. Give all but one of them an incoming edge."
    )


def traverse(indptr: list[int], indices: list[int], start: int, seen: bytearray) -> list[int]:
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


def strong_components(n: int, indptr: list[int], indices: list[int]) -> list[int]:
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


def has_neighbour(n: int, receivers: np.ndarray) -> np.ndarray:
    """Whether each agent hears at least one other (`d_i > 0`), as a boolean array."""
    return np.bincount(receivers, minlength=n) > 0


def out_lists(n: int, senders: np.ndarray, receivers: np.ndarray) -> tuple[list[int], list[int]]:
    """The edges as adjacency lists by sender (`indptr`, `indices`, compressed-row style)."""
    order = np.argsort(senders, kind="stable")
    indptr = np.concatenate([[0], np.cumsum(np.bincount(senders, minlength=n))])
    return indptr.tolist(), receivers[order].tolist()


def in_lists(n: int, senders: np.ndarray, receivers: np.ndarray) -> tuple[list[int], list[int]]:
    """The edges as adjacency lists by receiver (the edges are sorted by receiver)."""
    indptr = np.concatenate([[0], np.cumsum(np.bincount(receivers, minlength=n))])
    return indptr.tolist(), senders.tolist()


def candidate_root(n: int, senders: np.ndarray, receivers: np.ndarray) -> int | None:
    """A 0-based agent reaching all others, or None."""
    roots = np.flatnonzero(~has_neighbour(n, receivers))
    if roots.size > 1:
        return None
    indptr, indices = out_lists(n, senders, receivers)
    if roots.size == 1:
        candidate = int(roots[0])
    else:
        # The last start of a full traversal reaches all others if any agent does.
        seen, candidate = bytearray(n), 0
        for v in range(n):
            if not seen[v]:
                candidate = v
                traverse(indptr, indices, v, seen)
    reached = traverse(indptr, indices, candidate, bytearray(n))
    return candidate if len(reached) == n else None


def reachable(n: int, senders: np.ndarray, receivers: np.ndarray, start: int) -> list[int]:
    """The agents (0-based, unsorted) that `start`'s output reaches, `start` included."""
    indptr, indices = out_lists(n, senders, receivers)
    return traverse(indptr, indices, start, bytearray(n))


def spanning_tree_roots(n: int, senders: np.ndarray, receivers: np.ndarray) -> tuple[int, ...]:
    """The agents that reach all others, 1-based and sorted; empty without a spanning tree."""
    candidate = candidate_root(n, senders, receivers)
    if candidate is None:
        return ()
    indptr, indices = in_lists(n, senders, receivers)
    return tuple(sorted(v + 1 for v in traverse(indptr, indices, candidate, bytearray(n))))


def spanning_tree_problem(n: int, senders: np.ndarray, receivers: np.ndarray) -> str | None:
    """None if the graph has a directed spanning tree; otherwise what is wrong, in one line:
    the agents without a neighbour if there are two or more, otherwise the groups of agents
    that hear nobody outside their group and the agents the best candidate root does not
    reach."""
    roots = tuple(int(k) + 1 for k in np.flatnonzero(~has_neighbour(n, receivers)))
    if len(roots) > 1:
        return two_roots_message(roots)
    if candidate_root(n, senders, receivers) is not None:
        return None
    # The source components of the condensation: groups that hear nobody outside.
    comp = np.asarray(strong_components(n, *out_lists(n, senders, receivers)))
    cs, cr = comp[senders], comp[receivers]
    is_source = np.ones(comp.max() + 1, bool)
    is_source[cr[cs != cr]] = False
    members: dict[int, list[int]] = {}
    for v in np.flatnonzero(is_source[comp]).tolist():
        members.setdefault(int(comp[v]), []).append(v + 1)
    source_groups = sorted(members.values())
    indptr, indices = out_lists(n, senders, receivers)
    if roots:
        best = roots[0]
        why = "the only agent with no neighbour, so the only possible root"
        reach = traverse(indptr, indices, best - 1, bytearray(n))
    else:
        # The best candidate reaches the most agents; trying 8 groups bounds the cost.
        why, best, reach = "best candidate root", 0, []
        for g in source_groups[:8]:
            found = traverse(indptr, indices, g[0] - 1, bytearray(n))
            if len(found) > len(reach):
                best, reach = g[0], found
    seen = np.zeros(n, bool)
    seen[reach] = True
    unreached = (np.flatnonzero(~seen) + 1).tolist()
    listed = ", ".join("{" + agents_text(g) + "}" for g in source_groups[:5])
    if len(source_groups) > 5:
        listed += f", ... ({len(source_groups)} groups in all)"
    return (
        f"{_THEOREM}: no agent reaches all others. These {len(source_groups)} groups of agents "
        f"hear nobody outside their own group: {listed}. From agent {best} ({why}) agents "
        f"{agents_text(unreached)} are unreachable. Add edges so that one group is heard, "
        "directly or through others, by every other group."
    )
