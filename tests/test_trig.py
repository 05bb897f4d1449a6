"""``_trig``: the vectorised sine and cosine, against mpmath's correctly rounded values, and
the choice between them and XLA's own functions by the size of the whole batch."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import mpmath
import numpy as np
import pytest

from mascot import _trig

mpmath.mp.dps = 40
RNG = np.random.default_rng(7)
N = 1500


def _near_multiples() -> np.ndarray:
    """Doubles within a few units in the last place of ``k pi/2``, where the reduction
    cancels most digits."""
    k = RNG.integers(1, 2**29, N).astype(float)
    x = np.array([float(mpmath.mpf(int(v)) * mpmath.pi / 2) for v in k])
    return x + RNG.integers(-3, 4, N) * np.spacing(x)


SETS = {
    "reduced range": lambda: RNG.uniform(-np.pi / 4, np.pi / 4, N),
    "states": lambda: RNG.uniform(-100.0, 100.0, N),
    "large": lambda: RNG.uniform(-1e6, 1e6, N),
    "up to the limit": lambda: RNG.uniform(-_trig.LIMIT, _trig.LIMIT, N),
    "near multiples of pi/2": _near_multiples,
    "small": lambda: RNG.choice([-1.0, 1.0], N) * 10.0 ** RNG.uniform(-300.0, -1.0, N),
}


def _ulps(got: np.ndarray, exact: list) -> np.ndarray:
    """The error of ``got`` in units in the last place of the exact values."""
    ref = np.array([float(v) for v in exact])
    err = np.array([abs(mpmath.mpf(float(g)) - v) for g, v in zip(got, exact, strict=True)])
    return err.astype(float) / np.spacing(np.abs(ref))


@pytest.mark.parametrize("name", list(SETS))
@pytest.mark.parametrize("which", ["sin", "cos"])
def test_kernels_are_within_two_units_in_the_last_place(name, which):
    x = SETS[name]()
    kernel = {"sin": _trig.sin_kernel, "cos": _trig.cos_kernel}[which]
    exact = [getattr(mpmath, which)(mpmath.mpf(float(v))) for v in x]
    got = np.asarray(jax.jit(kernel)(jnp.asarray(x)))
    assert np.max(_ulps(got, exact)) <= 2.0


def test_sine_of_tiny_and_signed_zero_arguments_is_the_argument():
    x = np.array([0.0, -0.0, 5e-324, -1e-310, 1e-300, 2.0**-28, -(2.0**-28)])
    got = np.asarray(jax.jit(_trig.sin_kernel)(jnp.asarray(x)))
    np.testing.assert_array_equal(got, x)
    assert np.signbit(got[1]) and not np.signbit(got[0])
    np.testing.assert_array_equal(np.asarray(jax.jit(_trig.cos_kernel)(jnp.asarray(x))), 1.0)


def test_beyond_the_limit_the_value_is_the_sine_of_a_nearby_argument():
    """Between ``LIMIT`` and ``2^45``: within a few units in the last place of ``x``'s own
    rounding (``|d sin| <= 1``), and every value in [-1, 1]."""
    x = RNG.choice([-1.0, 1.0], N) * 10.0 ** RNG.uniform(np.log10(_trig.LIMIT), 13.5, N)
    for kernel, exact in ((_trig.sin_kernel, mpmath.sin), (_trig.cos_kernel, mpmath.cos)):
        got = np.asarray(jax.jit(kernel)(jnp.asarray(x)))
        ref = np.array([float(exact(mpmath.mpf(float(v)))) for v in x])
        assert np.all(np.abs(got - ref) <= 4 * np.spacing(np.abs(x)) + 2 * np.spacing(1.0))
        assert np.all(np.abs(got) <= 1.0)


def test_huge_and_non_finite_arguments():
    x = jnp.asarray([2.0**55, -3e17, 1e300, -np.finfo(np.float64).max, np.inf, -np.inf, np.nan])
    s, c = np.asarray(jax.jit(_trig.sin_kernel)(x)), np.asarray(jax.jit(_trig.cos_kernel)(x))
    np.testing.assert_array_equal(s[:4], 0.0)
    np.testing.assert_array_equal(c[:4], 1.0)
    assert np.all(np.isnan(s[4:])) and np.all(np.isnan(c[4:]))


def _primitives(jaxpr):
    """The names of the primitives of ``jaxpr`` and of the jaxprs inside it."""
    for eqn in jaxpr.eqns:
        yield eqn.primitive.name
        for value in eqn.params.values():
            inner = getattr(value, "jaxpr", value)
            if hasattr(inner, "eqns"):
                yield from _primitives(inner)


def _uses_xla(fn, x) -> bool:
    names = set(_primitives(jax.make_jaxpr(fn)(x).jaxpr))
    assert "custom_vmap_call" in names or "sin" in names or "cos" in names, names
    return bool(names & {"sin", "cos"})


@pytest.mark.parametrize("fn, xla", [(_trig.sin, jnp.sin), (_trig.cos, jnp.cos)])
def test_large_arrays_use_the_kernels(fn, xla):
    x = jnp.asarray(RNG.uniform(-50.0, 50.0, 4 * _trig.MIN_SIZE))
    assert not _uses_xla(fn, x)
    got = np.asarray(jax.jit(fn)(x))
    exact = np.asarray(xla(x))
    np.testing.assert_allclose(got, exact, rtol=0, atol=4 * np.spacing(1.0))
    # the kernels are not XLA's functions: some values differ in the last place
    assert np.any(got != exact)


@pytest.mark.parametrize("fn, xla", [(_trig.sin, jnp.sin), (_trig.cos, jnp.cos)])
def test_small_and_single_precision_arrays_are_xlas(fn, xla):
    small = jnp.asarray(RNG.uniform(-50.0, 50.0, _trig.MIN_SIZE - 1))
    single = jnp.asarray(RNG.uniform(-50.0, 50.0, 4 * _trig.MIN_SIZE)).astype(jnp.float32)
    for x in (small, single):
        assert _uses_xla(fn, x)
        np.testing.assert_array_equal(fn(x), xla(x))


def test_under_vmap_the_choice_is_made_for_the_whole_batch():
    """A batch of scalars, a batch of batches (members of an ensemble of networks) and an
    unbatched argument inside a vmap give what the function gives on the whole array."""
    x = jnp.asarray(RNG.uniform(-50.0, 50.0, (8, _trig.MIN_SIZE // 4)))
    whole = jax.jit(_trig.sin)(x)
    np.testing.assert_array_equal(jax.jit(jax.vmap(jax.vmap(_trig.sin)))(x), whole)
    flat = x.ravel()
    np.testing.assert_array_equal(jax.jit(jax.vmap(_trig.sin))(flat), whole.ravel())
    assert not _uses_xla(jax.vmap(_trig.sin), flat)
    # each row alone is too small for the kernels
    assert _uses_xla(jax.vmap(_trig.sin), x[0])
    # an unbatched argument: the function of it once (fusions may round differently)
    unbatched = jax.vmap(lambda a: _trig.cos(flat) * a)
    assert not _uses_xla(unbatched, jnp.arange(3.0))
    got = jax.jit(unbatched)(jnp.arange(3.0))
    np.testing.assert_allclose(got, jnp.arange(3.0)[:, None] * jnp.cos(flat), rtol=0, atol=1e-15)
