"""Small dense linear algebra for the per-agent Jacobian blocks."""

from __future__ import annotations

import jax
import jax.numpy as jnp
from jaxtyping import Array, Float

UNROLL_MAX = 32


def batched_inverse(M: Float[Array, "b w w"]) -> Float[Array, "b w w"]:
    """Inverses of a batch of small matrices by Gauss-Jordan elimination with partial pivoting.

    For ``W <= 32`` (the blocks of one agent) the loop over columns is unrolled at trace time:
    a few dozen fused array operations on the whole batch, several times faster on a CPU than
    one LAPACK call per block, and each later solve is a batched matrix-vector product. Larger
    blocks loop over the columns in the compiled code."""
    b, w, _ = M.shape
    A = jnp.concatenate([M, jnp.broadcast_to(jnp.eye(w, dtype=M.dtype), M.shape)], axis=2)
    rows = jnp.arange(w)

    def eliminate(k, A):
        col = jnp.where(rows[None, :] >= k, jnp.abs(A[:, :, k]), -1.0)
        piv = jnp.argmax(col, axis=1)
        pivot = jnp.take_along_axis(A, piv[:, None, None], axis=1)[:, 0]
        A = jnp.where((rows[None, :] == piv[:, None])[..., None], A[:, k][:, None, :], A)
        pivot = pivot / jnp.take(pivot, k, axis=1)[:, None]
        A = A - A[:, :, k][:, :, None] * pivot[:, None, :]
        return A.at[:, k].set(pivot)

    if w <= UNROLL_MAX:
        for k in range(w):
            A = eliminate(k, A)
    else:
        A = jax.lax.fori_loop(0, w, eliminate, A)
    return A[:, :, w:]


def batched_matvec(Minv: Float[Array, "b w w"], r: Float[Array, "b w"]) -> Float[Array, "b w"]:
    return jnp.einsum("bij,bj->bi", Minv, r)


def combine(weights: Float[Array, " s"], us: Float[Array, "s ..."]) -> Array:
    """``sum_j weights[j] us[j]`` over the stage axis, as a multiply-reduce that XLA fuses
    with its neighbours (a dot is a call of its own; 1-2 % faster, measured)."""
    return jnp.sum(weights.reshape((-1,) + (1,) * (us.ndim - 1)) * us, axis=0)
