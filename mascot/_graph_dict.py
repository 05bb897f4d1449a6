"""The `[graph]` table of a scenario file, read for [`mascot.Topology.from_dict`][].

The table gives exactly one of `edges` (`[j, i]` or `[j, i, weight]`, "agent `i` hears agent
`j`"), `adjacency` (rows of `a_ij`, row = receiver) or `generator` (`path`, `ring`, `star`,
`complete`, `random`, with their options), and `n` where the form needs it. A bad value raises
[`mascot.TopologyError`][] whose message starts with the key path inside the table
(`edges[3]: [2, 2] is a self-loop ...`); the error's `key_path` and `problem` hold the two
parts, so that a scenario file can name the path from its top level.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from ._errors import MascotError, TopologyError
from ._graph_generators import (
    Edges,
    complete_edges,
    path_edges,
    random_edges,
    ring_edges,
    star_edges,
)
from ._keypath import (
    check_interval,
    check_keys,
    check_kind,
    check_number,
    check_pair,
    fail_with,
    show,
)

MAX_AGENTS = 1_000_000
GENERATORS: dict[str, tuple[str, ...]] = {
    "path": ("weight",),
    "ring": ("weight",),
    "star": ("centre", "weight"),
    "complete": ("weight",),
    "random": ("mean_in_degree", "rooted", "seed", "weight_range"),
}


_fail = fail_with(TopologyError)


def _integer(value: Any, path: str, minimum: int | None = None) -> int:
    return check_number(value, path, _fail, integer=True, minimum=minimum)


def _agent_count(value: Any, path: str, minimum: int = 1) -> int:
    n = _integer(value, path, minimum)
    if n > MAX_AGENTS:
        _fail(path, f"{n} agents; at most {MAX_AGENTS}")
    return n


def read_graph_table(data: Mapping[str, Any], *, seed: int | None = None) -> Edges:
    """The edges of a `[graph]` table as `(n, senders, receivers, weights)`, 0-based.

    **Arguments:**

    - `data`: the table.
    - `seed`: the seed of the random generator when the table gives no `seed`.

    **Returns:** the fields of the `Topology` it describes.
    """
    if not isinstance(data, Mapping):
        _fail("", f"must be a table, got {type(data).__name__}")
    forms = [k for k in ("edges", "adjacency", "generator") if k in data]
    if len(forms) != 1:
        _fail(
            "",
            "give exactly one of edges, adjacency or generator"
            + (f", got {', '.join(forms)}" if forms else ""),
        )
    form = forms[0]
    if form == "generator":
        edges = _generated(data, seed)
        form = "weight_range" if data["generator"] == "random" else "weight"
    else:
        check_keys(data, ("n", form), "", _fail)
        n = data.get("n")
        if n is not None:
            n = _agent_count(n, "n")
        edges = _adjacency(data["adjacency"], n) if form == "adjacency" else _edges(data[form], n)
    _check_in_degrees(edges, form)
    return edges


def _check_in_degrees(edges: Edges, path: str) -> None:
    """Fails when an in-degree `d_i`, the sum of the weights agent `i` hears, overflows."""
    n, _, receivers, weights = edges
    with np.errstate(over="ignore"):
        degrees = np.bincount(receivers, weights=weights, minlength=n)
    bad = np.flatnonzero(~np.isfinite(degrees))
    if bad.size:
        _fail(
            path,
            f"the in-degree d_{bad[0] + 1} (the sum of the weights agent {bad[0] + 1} hears) "
            "overflows float64; give smaller weights",
        )


def _edges(edges: Any, n: int | None) -> Edges:
    if not isinstance(edges, list):
        _fail("edges", f"must be a list of [j, i] or [j, i, weight] (i hears j), got {show(edges)}")
    senders, receivers, weights, seen = [], [], [], {}
    for k, e in enumerate(edges):
        where = f"edges[{k}]"
        if not isinstance(e, list) or len(e) not in (2, 3):
            _fail(where, f"must be [j, i] or [j, i, weight] (agent i hears agent j), got {show(e)}")
        j, i = (_integer(v, f"{where}[{q}]") for q, v in enumerate(e[:2]))
        for q, a in ((0, j), (1, i)):
            if a < 1 or (n is not None and a > n):
                valid = f"1..{n}" if n is not None else "1, 2, ..."
                _fail(f"{where}[{q}]", f"agent {a} is out of range; agents are numbered {valid}")
        if i == j:
            _fail(where, f"{e!r} is a self-loop (agent {i} would hear itself); a_ii = 0, remove it")
        w = 1.0
        if len(e) == 3:
            w = check_number(e[2], f"{where}[2]", _fail)
            if not w > 0:
                _fail(
                    f"{where}[2]",
                    f"weight {w!r} of edge {j} -> {i}; weights a_ij must be > 0 (leave the edge "
                    "out instead)",
                )
        if (j, i) in seen:
            _fail(
                where,
                f"duplicate edge {j} -> {i}: also graph.edges[{seen[(j, i)]}]; give each edge once",
            )
        seen[(j, i)] = k
        senders.append(j)
        receivers.append(i)
        weights.append(float(w))
    if n is None:
        if not edges:
            _fail("", "edges is empty, so give n (the number of agents)")
        n = max(max(senders), max(receivers))
        if n > MAX_AGENTS:
            _fail("edges", f"names agent {n}; at most {MAX_AGENTS} agents")
    s, r = np.asarray(senders, int) - 1, np.asarray(receivers, int) - 1
    return n, s, r, np.asarray(weights)


def adjacency_edges(A: np.ndarray) -> Edges:
    """The edges of a validated adjacency matrix `A[i-1, j-1] = a_ij` (zeros are no edges)."""
    r, s = np.nonzero(A)
    return A.shape[0], s, r, A[r, s]


def _adjacency(A: Any, n: int | None) -> Edges:
    path = "adjacency"
    if not isinstance(A, list) or not A:
        _fail(path, f"must be a square matrix, a list of n rows of n numbers, got {show(A)}")
    size = len(A)
    if n is not None and size != n:
        _fail(path, f"has {size} rows but graph.n = {n}")
    rows = []
    for i, row in enumerate(A):
        if not isinstance(row, list) or len(row) != size:
            got = f"{len(row)} entries" if isinstance(row, list) else show(row)
            _fail(f"{path}[{i}]", f"must be a row of n = {size} numbers, got {got}")
        vals = []
        for j, v in enumerate(row):
            v = check_number(v, f"{path}[{i}][{j}]", _fail)
            if v < 0:
                _fail(
                    f"{path}[{i}][{j}]",
                    f"is {v!r}; a_ij (the weight with which agent {i + 1} hears agent "
                    f"{j + 1}) must be >= 0, 0 for no edge",
                )
            if i == j and v != 0:
                _fail(
                    f"{path}[{i}][{j}]",
                    f"is {v!r}: a self-loop (agent {i + 1} would hear itself); the diagonal "
                    "must be 0",
                )
            vals.append(float(v))
        rows.append(vals)
    return adjacency_edges(np.asarray(rows))


def _generated(g: Mapping[str, Any], top_seed: int | None) -> Edges:
    kind = check_kind(g["generator"], "generator", _fail, tuple(GENERATORS), "generator")
    check_keys(g, ("generator", "n", *GENERATORS[kind]), "", _fail)
    if "n" not in g:
        _fail("n", f"missing (required by generator {kind!r}): the number of agents")
    n = _agent_count(g["n"], "n", minimum=2 if kind == "ring" else 1)
    try:
        if kind == "random":
            return _random(g, n, top_seed)
        weight = float(check_number(g.get("weight", 1.0), "weight", _fail, positive=True))
        if kind == "star":
            centre = _integer(g.get("centre", 1), "centre", minimum=1)
            if centre > n:
                _fail("centre", f"agent {centre} is out of range; agents are 1..{n}")
            edges = star_edges(n, centre)
        else:
            edges = {"path": path_edges, "ring": ring_edges, "complete": complete_edges}[kind](n)
    except TopologyError as err:
        if hasattr(err, "key_path"):
            raise
        _fail("", str(err))
    except MascotError as err:
        _fail("", str(err))
    n, s, r, w = edges
    return n, s, r, w * weight if weight != 1.0 else w


def _random(g: Mapping[str, Any], n: int, top_seed: int | None) -> Edges:
    rooted = g.get("rooted", False)
    if not isinstance(rooted, bool):
        _fail("rooted", f"must be true or false, got {show(rooted)}")
    low = (n - 1) / n if rooted else 1.0
    high = (n - 1) ** 2 / n if rooted else float(n - 1)
    mean = check_number(g.get("mean_in_degree", min(2.0, high)), "mean_in_degree", _fail)
    if not low - 1e-9 <= mean <= high + 1e-9:
        _fail(
            "mean_in_degree",
            f"is {mean!r}; for n = {n} ({'rooted' if rooted else 'not rooted'}) it "
            f"must lie in [{low:g}, {high:g}]",
        )
    seed = g.get("seed", top_seed)
    if seed is None:
        _fail(
            "seed", "missing: the random generator needs a seed (graph.seed or the top-level seed)"
        )
    _integer(seed, "seed", minimum=0)
    wr = check_pair(g.get("weight_range", [1.0, 1.0]), "weight_range", _fail)
    lo, hi = (float(check_number(v, f"weight_range[{k}]", _fail)) for k, v in enumerate(wr))
    check_interval(lo, hi, "weight_range", _fail)
    if not lo > 0:
        _fail("weight_range", f"needs 0 < low <= high, got [{lo:g}, {hi:g}]")
    return random_edges(n, mean, rooted=rooted, seed=seed, weight_range=(lo, hi))


def written_table(data: Mapping[str, Any], topology: Any) -> dict[str, Any]:
    """The `[graph]` table that rebuilds `topology`, read from `data`, when a resolved scenario
    is written back: a deterministic generator and an adjacency matrix as given (with `n`),
    edges and a random draw as the edges they gave ([`mascot.Topology.to_dict`][])."""
    kind = data.get("generator")
    if kind is not None and kind != "random":
        table: dict[str, Any] = {"generator": kind, "n": topology.n}
        if kind == "star":
            table["centre"] = data.get("centre", 1)
        weight = float(data.get("weight", 1.0))
        if weight != 1.0:
            table["weight"] = weight
        return table
    if "adjacency" in data:
        return {"n": topology.n, "adjacency": data["adjacency"]}
    return topology.to_dict()
