"""Validation of the edges of a communication graph, in the forms [`mascot.Topology`][] takes.

Agents are numbered from 1 in every message, also where the arrays are 0-based.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from jaxtyping import ArrayLike

from ._errors import TopologyError
from ._graph_generators import Edges, is_index


def checked_fields(n: Any, senders: ArrayLike, receivers: ArrayLike, weights: ArrayLike) -> Edges:
    """The fields of a `Topology` from 0-based edges `senders[k] -> receivers[k]` with weights
    `weights[k]`, in any order: validated (agents in range, no self-loop, weights finite and
    > 0, no duplicate edge) and sorted by (receiver, sender)."""
    if not is_index(n) or n < 1:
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
    return n, s, r, w


def edges_from_list(
    edges: Sequence[Sequence[Any]] | np.ndarray,
    n: int | None,
    weights: Sequence[float] | np.ndarray | None,
) -> Edges:
    """The 0-based fields of the 1-based edges of [`mascot.Topology.from_edges`][] (pairs or
    triples, or an `(e, 2)` / `(e, 3)` array), with `n` the largest agent when not given."""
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
                if not is_index(x):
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
    if not is_index(n) or n < 1:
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
    return n, s - 1, r - 1, w
