"""Small dense linear algebra for the per-agent Jacobian blocks."""

from __future__ import annotations

import jax.numpy as jnp
from jaxtyping import Array, Float


def batched_inverse(M: Float[Array, "b w w"]) -> Float[Array, "b w w"]:
    """Inverses of a batch of small matrices by Gauss-Jordan elimination with partial pivoting.

    The loop over columns is unrolled at trace time: for the ``W x W`` blocks of one agent
    (``W`` about 5 to 30) this is a few dozen fused array operations on the whole batch, several
    times faster on a CPU than one LAPACK call per block, and each later solve is a batched
    matrix-vector product."""
    b, w, _ = M.shape
    A = jnp.concatenate([M, jnp.broadcast_to(jnp.eye(w, dtype=M.dtype), M.shape)], axis=2)
    rows = jnp.arange(w)
    for k in range(w):
        col = jnp.where(rows[None, :] >= k, jnp.abs(A[:, :, k]), -1.0)
        piv = jnp.argmax(col, axis=1)
        pivot = jnp.take_along_axis(A, piv[:, None, None], axis=1)[:, 0]
        A = jnp.where((rows[None, :] == piv[:, None])[..., None], A[:, k][:, None, :], A)
        pivot = pivot / pivot[:, k : k + 1]
        A = A - A[:, :, k][:, :, None] * pivot[:, None, :]
        A = A.at[:, k].set(pivot)
    return A[:, :, w:]


def batched_matvec(Minv: Float[Array, "b w w"], r: Float[Array, "b w"]) -> Float[Array, "b w"]:
    return jnp.einsum("bij,bj->bi", Minv, r)
