"""The inverses of the Jacobian blocks' iteration matrices: unrolled Gauss-Jordan elimination
for small blocks, LAPACK's LU above, both against NumPy, on matrices that need pivoting."""

import jax.numpy as jnp
import numpy as np
import pytest

from mascot._solver import _linalg


@pytest.mark.parametrize("w", [1, 2, 11, _linalg.UNROLL_MAX, _linalg.UNROLL_MAX + 1, 28])
def test_batched_inverse_against_numpy(w):
    rng = np.random.default_rng(w)
    m = rng.normal(size=(4, w, w)) + 3.0 * np.eye(w)
    # a zero pivot in the first column and a permuted block: elimination without row exchanges
    # would divide by zero
    if w > 1:
        m[1, 0, 0] = 0.0
    m[2] = m[2][rng.permutation(w)]
    m[3] = np.diag(10.0 ** rng.uniform(-3, 3, size=w)) @ m[3]  # badly scaled rows
    inv = np.asarray(_linalg.batched_inverse(jnp.asarray(m)))
    np.testing.assert_allclose(inv, np.linalg.inv(m), rtol=1e-9, atol=1e-12)
    for b in range(4):
        np.testing.assert_allclose(m[b] @ inv[b], np.eye(w), atol=1e-9)
