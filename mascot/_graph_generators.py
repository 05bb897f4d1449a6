"""The edges of standard and random communication graphs, behind [`mascot.Topology.path`][],
[`mascot.Topology.ring`][], [`mascot.Topology.star`][], [`mascot.Topology.complete`][] and
[`mascot.Topology.random`][].

Each function returns `(n, senders, receivers, weights)`, the fields of a `Topology` with
0-based agent indices; an edge `j -> i` means "agent `i` hears agent `j`".
"""

from __future__ import annotations

import math

import numpy as np

from ._errors import TopologyError

Edges = tuple[int, np.ndarray, np.ndarray, np.ndarray]


def is_index(x: object) -> bool:
    """Whether `x` is an integer (a Python or NumPy int, not a bool)."""
    return isinstance(x, int | np.integer) and not isinstance(x, bool | np.bool_)


def _check_n(n: object, minimum: int = 1) -> int:
    if not is_index(n) or n < minimum:  # type: ignore[operator]
        raise TopologyError(f"n must be an integer >= {minimum} (the number of agents), got {n!r}")
    return int(n)  # type: ignore[arg-type]


def _unit(n: int, senders: np.ndarray, receivers: np.ndarray) -> Edges:
    return n, senders, receivers, np.ones(senders.shape[0])


def path_edges(n: int) -> Edges:
    """The path `1 -> 2 -> ... -> n`: agent `k + 1` hears agent `k`. Agent 1 is the root
    (case C2)."""
    n = _check_n(n)
    k = np.arange(n - 1)
    return _unit(n, k, k + 1)


def ring_edges(n: int) -> Edges:
    """The directed ring `1 -> 2 -> ... -> n -> 1`; strongly connected (case C1). Needs
    `n >= 2`."""
    n = _check_n(n, 2)
    k = np.arange(n)
    return _unit(n, k, (k + 1) % n)


def star_edges(n: int, centre: int = 1) -> Edges:
    """Agent `centre` broadcasts to all others and hears nobody, so it is the root (case C2)."""
    n = _check_n(n)
    if not is_index(centre) or not 1 <= centre <= n:
        raise TopologyError(f"centre must be an agent in 1..{n}, got {centre!r}")
    others = np.delete(np.arange(n), int(centre) - 1)
    return _unit(n, np.full(n - 1, int(centre) - 1), others)


def complete_edges(n: int) -> Edges:
    """Every agent hears every other agent (`n (n - 1)` edges; case C1 for `n >= 2`)."""
    n = _check_n(n)
    receivers, senders = np.divmod(np.arange(n * n), n)
    keep = receivers != senders
    return _unit(n, senders[keep], receivers[keep])


def random_edges(
    n: int,
    mean_in_degree: float,
    *,
    rooted: bool = False,
    seed: int | np.random.Generator = 0,
    weight_range: tuple[float, float] = (1.0, 1.0),
) -> Edges:
    """A random digraph that always contains a directed spanning tree (Theorem 1).

    A random permutation orders the agents; each agent after the first hears a uniformly
    chosen earlier one (a random recursive tree, depth `O(log n)`). Then distinct random
    edges `j -> i` (no self-loops) are added until there are exactly
    `round(mean_in_degree * n)` edges. With `rooted=True` the first agent of the
    permutation, the root, hears nobody (case C2); otherwise it hears at least one agent
    (case C1). Weights are uniform in `weight_range`. Time and memory are
    `O(n * mean_in_degree)`; nothing of size `n x n` is built unless the graph is that dense.

    **Arguments:**

    - `n`: the number of agents, `>= 1` (`n = 1` needs `rooted=True`).
    - `mean_in_degree`: the mean number of neighbours per agent, at least what the tree
      gives (`1`, or `(n - 1) / n` if rooted) and at most `n - 1` (`(n - 1)^2 / n` if rooted).
    - `rooted`: whether one agent hears nobody.
    - `seed`: passed to `numpy.random.default_rng`; equal seeds give equal graphs.
    - `weight_range`: `(low, high)` with `0 < low <= high`, finite.
    """
    n = _check_n(n)
    if not rooted and n == 1:
        raise TopologyError(
            "n=1 with rooted=False is impossible: a single agent hears nobody, so it is a root; "
            "pass rooted=True"
        )
    min_edges = n - 1 if rooted else n
    max_edges = (n - 1) ** 2 if rooted else n * (n - 1)
    valid = f"[{min_edges / n:g}, {max_edges / n:g}] for n={n}, rooted={rooted}"
    if (
        isinstance(mean_in_degree, bool)
        or not isinstance(mean_in_degree, int | float | np.integer | np.floating)
        or not math.isfinite(mean_in_degree)
    ):
        raise TopologyError(
            f"mean_in_degree must be a finite number in {valid}, got {mean_in_degree!r}"
        )
    target = mean_in_degree * n
    if not min_edges - 1e-9 <= target <= max_edges + 1e-9:
        raise TopologyError(
            f"mean_in_degree must lie in {valid} (the spanning tree alone gives {min_edges} "
            f"edges, and there are at most {max_edges}), got {mean_in_degree!r}"
        )
    target = min(max(round(target), min_edges), max_edges)
    try:
        low, high = (float(x) for x in weight_range)
    except (TypeError, ValueError) as e:
        raise TopologyError(f"weight_range must be a pair (low, high), got {weight_range!r}") from e
    if not (math.isfinite(low) and math.isfinite(high) and 0 < low <= high):
        raise TopologyError(
            f"weight_range must satisfy 0 < low <= high, both finite, got {weight_range!r}"
        )

    rng = np.random.default_rng(seed)
    perm = rng.permutation(n)
    k = np.arange(1, n)
    parent = np.minimum((rng.random(n - 1) * k).astype(np.int64), k - 1)
    senders, receivers = [perm[parent]], [perm[1:]]
    if not rooted:
        senders.append(perm[rng.integers(1, n, size=1)])
        receivers.append(perm[:1])
    taken = np.concatenate(receivers) * n + np.concatenate(senders)
    allowed = perm[1:] if rooted else perm  # receivers of extra edges
    need = target - taken.size
    if need > (max_edges - taken.size) // 2:
        # Dense: enumerate the free pairs (there are O(target) of them) and pick some.
        r, s = np.repeat(allowed, n), np.tile(np.arange(n), allowed.size)
        free = r * n + s
        free = free[(r != s) & ~np.isin(free, taken)]
        extra = free[np.sort(rng.choice(free.size, size=need, replace=False))]
    else:
        # Sparse: rejection sampling; at least half of all candidates are free.
        parts: list[np.ndarray] = []
        while need > 0:
            size = need + need // 4 + 16
            r = allowed[rng.integers(0, allowed.size, size=size)]
            s = rng.integers(0, n - 1, size=size)
            s = s + (s >= r)  # uniform over the senders other than r
            new = r * n + s
            new = new[~np.isin(new, taken)]
            new = np.sort(new)
            new = new[np.concatenate([[True], new[1:] != new[:-1]])]
            if new.size > need:
                new = new[np.sort(rng.permutation(new.size)[:need])]
            parts.append(new)
            taken = np.concatenate([taken, new])
            need -= new.size
        extra = np.concatenate(parts) if parts else np.zeros(0, np.int64)
    keys = np.concatenate([np.concatenate(receivers) * n + np.concatenate(senders), extra])
    r, s = np.divmod(keys, n)
    w = np.full(keys.size, low) if low == high else rng.uniform(low, high, size=keys.size)
    return n, s, r, w
