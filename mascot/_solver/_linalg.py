"""Small dense linear algebra for the per-agent Jacobian blocks."""

from __future__ import annotations

import jax.numpy as jnp
from jaxtyping import Array, Float

UNROLL_MAX = 20


def batched_inverse(M: Float[Array, "b w w"]) -> Float[Array, "b w w"]:
    """Inverses of a batch of small matrices.

    For `W <= 20` (one agent's block up to order m = 3 with a parameter per step) by
    Gauss-Jordan elimination with partial pivoting, the loop over columns unrolled at trace
    time: a few dozen fused array operations on the whole batch instead of one LAPACK call per
    block, and each later solve is a batched matrix-vector product. Larger blocks use LAPACK's
    LU (`jnp.linalg.inv`): the unrolled elimination grows the program like `W^2`, and its
    compilation with it."""
    b, w, _ = M.shape
    if w > UNROLL_MAX:
        return jnp.linalg.inv(M)
    A = jnp.concatenate([M, jnp.broadcast_to(jnp.eye(w, dtype=M.dtype), M.shape)], axis=2)
    rows = jnp.arange(w)
    for k in range(w):
        col = jnp.where(rows[None, :] >= k, jnp.abs(A[:, :, k]), -1.0)
        piv = jnp.argmax(col, axis=1)
        pivot = jnp.take_along_axis(A, piv[:, None, None], axis=1)[:, 0]
        A = jnp.where((rows[None, :] == piv[:, None])[..., None], A[:, k][:, None, :], A)
        pivot = pivot / jnp.take(pivot, k, axis=1)[:, None]
        A = A - A[:, :, k][:, :, None] * pivot[:, None, :]
        A = A.at[:, k].set(pivot)
    return A[:, :, w:]


def batched_matvec(Minv: Float[Array, "b w w"], r: Float[Array, "b w"]) -> Float[Array, "b w"]:
    return jnp.einsum("bij,bj->bi", Minv, r)


def combine(weights: Float[Array, " s"], us: Float[Array, "s ..."]) -> Array:
    """`sum_j weights[j] us[j]` over the stage axis, as a multiply-reduce that XLA fuses
    with its neighbours (a dot is a call of its own)."""
    return jnp.sum(weights.reshape((-1,) + (1,) * (us.ndim - 1)) * us, axis=0)
