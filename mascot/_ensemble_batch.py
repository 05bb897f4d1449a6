"""A worker's batch of ensemble members, kept as NumPy arrays between rounds.

Taking and putting rows of varying counts as JAX operations would compile each new shape;
NumPy does it in place, and the compiled loop takes the arrays as they are."""

from __future__ import annotations

import equinox as eqx
import jax
import numpy as np


def host(tree):
    """`tree` with writable NumPy arrays for its arrays."""
    return jax.tree.map(lambda a: np.array(a) if eqx.is_array(a) else a, tree)


def take(tree, idx):
    return jax.tree.map(lambda a: a[idx] if eqx.is_array(a) else a, tree)


def put(tree, idx, part) -> None:
    """Write `part` into the rows `idx` of `tree` (NumPy arrays), in place."""
    for a, p in zip(jax.tree.leaves(tree), jax.tree.leaves(part), strict=True):
        a[idx] = p


def join(parts):
    return jax.tree.map(lambda *a: np.concatenate(a), *parts)


class Batch:
    """A worker's batch: every slot's state and parameters (NumPy), and the member in it (-1:
    an empty slot, whose state is not running). Starts empty, from a `filler` state and
    parameters of the batch's size (`Pool.filler`)."""

    def __init__(self, state, groups, rows: tuple | None = None):
        self.state, self.groups = state, groups
        self.members = np.full(int(state.t.shape[0]), -1)
        if rows is not None:
            self.insert([rows])

    @property
    def slots(self) -> int:
        return self.members.size

    def insert(self, items: list) -> None:
        """Put `(members, state, groups)` parts into empty slots."""
        if not items:
            return
        members = np.concatenate([m for m, _, _ in items])
        at = np.flatnonzero(self.members < 0)[: members.size]
        put(self.state, at, join([s for _, s, _ in items]))
        put(self.groups, at, join([g for _, _, g in items]))
        self.members[at] = members

    def remove(self, rows: np.ndarray) -> tuple:
        """The `(members, state, groups)` of the slots `rows`, which become empty."""
        out = (self.members[rows], take(self.state, rows), take(self.groups, rows))
        self.members[rows] = -1
        return out

    def resized(self, state, groups) -> Batch:
        """This batch's members in a batch of another size (its empty `state`, `groups`)."""
        return Batch(state, groups, self.remove(np.flatnonzero(self.members >= 0)))


__all__ = ["Batch", "host", "join", "put", "take"]
