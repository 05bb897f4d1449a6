"""``_once``: an agent's sines and cosines computed once by XLA, with the same values and
derivatives as the function it rewrites."""

from __future__ import annotations

import re

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import example2_closed_loop, plain_field

from mascot._groups import _agent_field
from mascot._runtime import _once
from mascot._runtime._once import once


@jax.jit
def _inner(x):
    return jnp.cos(3.0 * x) * x


def _scalar(x):
    """Sines and cosines at several arguments, one inside a nested ``jit`` and one reused."""
    s = jnp.sin(x)
    return s * jnp.cos(x**2) + _inner(s) + jnp.tanh(s) * jnp.sin(x)


class _Model(eqx.Module):
    scale: jax.Array
    law: object  # a function: not an array, held fixed by ``once``

    def __call__(self, x):
        return self.law(self.scale * x)


X = np.array([-7.3, -1.0, -0.0, 0.0, 0.4, 2.5, 1e6])


def test_values_are_the_functions_bit_for_bit():
    np.testing.assert_array_equal(jax.vmap(once(_scalar))(X), jax.vmap(_scalar)(X))


def test_compiled_values_are_the_functions():
    got = jax.jit(jax.vmap(once(_scalar)))(X)
    np.testing.assert_allclose(got, jax.jit(jax.vmap(_scalar))(X), rtol=1e-15, atol=1e-15)


@pytest.mark.parametrize("order", [1, 2])
def test_derivatives_are_the_functions(order):
    d, d_once = _scalar, once(_scalar)
    for _ in range(order):
        d, d_once = jax.grad(d), jax.grad(d_once)
    np.testing.assert_allclose(jax.vmap(d_once)(X), jax.vmap(d)(X), rtol=1e-15, atol=1e-15)


def test_pytrees_with_non_array_leaves_under_vmap():
    model = _Model(scale=jnp.asarray(2.0), law=lambda x: jnp.stack([jnp.sin(x), jnp.cos(x)]))
    got = jax.vmap(once(lambda m, x: m(x)), in_axes=(None, 0))(model, X)
    np.testing.assert_array_equal(got, jax.vmap(model)(X))


def test_non_finite_arguments_give_what_sin_and_cos_give():
    x = jnp.asarray([np.inf, -np.inf, np.nan])
    for f in (jnp.sin, jnp.cos):
        assert np.all(np.isnan(once(f)(x)))
        assert np.all(np.isnan(f(x)))


def test_the_closed_loop_field_and_its_blocks_are_unchanged():
    closed, y = example2_closed_loop()
    t = jnp.asarray(0.7)
    f, u = closed.rhs_and_control(t, y)
    f_plain, u_plain = plain_field(closed, t, y)
    np.testing.assert_array_equal(f[0], f_plain[0])
    np.testing.assert_array_equal(u[0], u_plain[0])
    jac = closed.linearise(t, y)[2][0]
    (g,), s = closed.groups, closed.inputs(t, y)

    def block(a, c, w, s_):
        return jax.jacfwd(lambda w_: _agent_field(closed.design, g.layout, a, c, w_, t, s_)[0])(w)

    np.testing.assert_allclose(jac, jax.vmap(block)(g.agents, g.const, y[0], s[0]), rtol=1e-14)


def _trig_count(text: str) -> int:
    return len(re.findall(r"\b(?:stablehlo\.)?(?:sine|cosine)\b", text))


@pytest.mark.skipif(
    jax.default_backend() != "cpu" or not _once.JAXPR_TYPES,
    reason="the rewrite is for XLA's CPU compiler, with a JAX whose jaxpr types are public",
)
def test_each_sine_and_cosine_is_compiled_at_most_once():
    """XLA copies a cheap ``sin`` into every fusion that reads it; the rewritten field
    compiles to no more sines and cosines than it traces to (without it, Example 2 compiled
    23 from the 11 it traced)."""
    closed, y = example2_closed_loop()
    lowered = jax.jit(lambda t, w: closed.rhs_and_control(t, (w,))).lower(0.7, y[0])
    traced = _trig_count(lowered.as_text())
    compiled = len(re.findall(r" (?:sine|cosine)\(", lowered.compile().as_text()))
    assert traced > 0
    assert compiled <= traced
