"""A large group's field evaluated in independent pieces, one per thread of the CPU client:
the same field as one vectorised evaluation, and the state handed to the field kept once."""

from __future__ import annotations

import re

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import example2_closed_loop, plain_field

from mascot import _groups
from mascot._solver._field import field


@pytest.mark.parametrize(
    ("k", "threads", "minimum", "cuts"),
    [
        (10_000, 2, 1024, [0, 5000, 10_000]),
        (10_000, 1, 1024, [0, 10_000]),
        (1_500, 2, 1024, [0, 1_500]),  # two pieces would be under the minimum
        (3_000, 4, 1024, [0, 1_500, 3_000]),  # three pieces would be under it
        (40, 3, 8, [0, 13, 26, 40]),
    ],
)
def test_cuts(monkeypatch, k, threads, minimum, cuts):
    monkeypatch.setattr(_groups, "client_threads", lambda: threads)
    monkeypatch.setattr(_groups, "PIECE_MIN_AGENTS", minimum)
    assert _groups._pieces(k) == cuts


@pytest.mark.parametrize("threads", [1, 2, 3])
def test_the_field_in_pieces_is_the_field(monkeypatch, threads):
    monkeypatch.setattr(_groups, "client_threads", lambda: threads)
    monkeypatch.setattr(_groups, "PIECE_MIN_AGENTS", 8)
    closed, y = example2_closed_loop(n=40, seed=1)
    rng = np.random.default_rng(threads)
    y = (y[0] + jnp.asarray(0.2 * rng.normal(size=y[0].shape)),)
    t = jnp.asarray(1.3)
    f, u = closed.rhs_and_control(t, y)
    f_plain, u_plain = plain_field(closed, t, y)
    np.testing.assert_allclose(f[0], f_plain[0], rtol=1e-15, atol=1e-300)
    np.testing.assert_allclose(u[0], u_plain[0], rtol=1e-15, atol=1e-300)
    # compiled anew for this thread count (``field``'s own program would be reused)
    seen, cut = [], _groups._pieces
    monkeypatch.setattr(_groups, "_pieces", lambda k: seen.append(len(cut(k)) - 1) or cut(k))
    f_jit, u_jit = jax.jit(lambda t_, w: field.__wrapped__(closed, t_, (w,)))(t, y[0])
    assert seen == [threads]
    np.testing.assert_allclose(f_jit[0], f_plain[0], rtol=1e-14, atol=1e-300)
    np.testing.assert_allclose(u_jit[0], u_plain[0], rtol=1e-14, atol=1e-300)


@pytest.mark.skipif(jax.default_backend() != "cpu", reason="the rewrite is for XLA's CPU compiler")
def test_a_stage_state_is_computed_once_for_the_field():
    """A stage's state ``y + h k`` is read by every loop fusion of the field; kept, it is
    computed once, so the stage derivative ``k`` is read by one kernel (without it, by each
    of the field's fusions)."""
    closed, y = example2_closed_loop(n=200)
    t = jnp.asarray(0.4)
    fn = jax.jit(lambda w, k: field(closed, t, (w + 1e-3 * k,))[0][0])
    text = fn.lower(y[0], jnp.ones_like(y[0])).compile().as_text()
    entry = text[text.index("ENTRY") :]
    k = re.search(r"%(\S+) = f64\[200,11\]\S* parameter\(1\)", entry).group(1)
    readers = [
        line for line in entry.splitlines() if re.search(rf"\(.*%{re.escape(k)}(?![\w.])", line)
    ]
    assert len(readers) == 1, readers
