"""Sine and cosine that XLA's CPU compiler vectorises, for large float64 arrays.

XLA's CPU ``sin`` and ``cos`` of float64 cost several times a multiply-add per element; a
polynomial kernel written in elementwise operations fuses and vectorises with the rest of the
field. :func:`sin_kernel` and :func:`cos_kernel` reduce the argument by Cody and Waite's method
to ``r = x - k pi/2`` with ``|r| <= pi/4`` (``pi/2`` in four parts, the first three of 23
significant bits, so that ``k p_i`` is exact for ``|k| < 2^30``), evaluate ``sin r`` or
``cos r`` as a polynomial of degree 13 or 14 (near-minimax coefficients, fitted by
iteratively reweighted least squares in 60-digit arithmetic; polynomial errors below 3e-17),
and pick the quadrant from ``k mod 4``.

- Within ``|x| <= LIMIT = 2^30 pi/2`` (about 1.7e9) they are within 2 units in the last
  place of the correctly rounded value (measured against mpmath: ``tests/test_trig.py``),
  with ``sin x = x`` exactly for ``|x| < 2^-27`` (sign of zero and subnormals kept).
- Beyond, the products ``k p_i`` round, and the result is the sine of a number within a few
  units in the last place of ``x`` (a second reduction keeps ``r`` in range); from
  ``|x| >= 2^55``, where one unit in the last place exceeds ``2 pi`` and every value in
  ``[-1, 1]`` is the sine of such a number, ``sin x = 0`` and ``cos x = 1``. An argument that
  large carries its own rounding: a state of 1.7e9 integrated at a relative tolerance of
  1e-9 is uncertain by about 2 radians already, so the correctly rounded sine of the
  rounded argument is no more right than these.
- ``sin`` and ``cos`` of infinities and NaN are NaN.

:func:`sin` and :func:`cos` use the kernels for float64 arrays of at least ``MIN_SIZE``
elements and XLA's functions for the others, so that a small network (the paper's cases) is
computed as before, bit for bit. Under ``vmap`` they see the whole batched array
(``custom_vmap``): the choice is made for all agents and members at once. They take no
derivatives themselves: ``_once`` wraps them in ``custom_jvp`` rules.
"""

from __future__ import annotations

import jax.numpy as jnp
from jax.custom_batching import custom_vmap
from jaxtyping import Array, Float

# pi/2 as p_0 + p_1 + p_2 + p_3, the first three of 23 significant bits (0x1.921fb4p+0,
# 0x1.4442dp-24, 0x1.846988p-48) and the rest rounded (0x1.8cc51701b839ap-72)
PIO2 = (1.570796251296997, 7.549789415861596e-08, 5.390302529957765e-15, 3.2820035428735005e-22)
TWO_OVER_PI = 0.6366197723675814
LIMIT = 2.0**30 * 1.5707963267948966  # where k p_i stops being exact
HUGE = 2.0**55  # from here one unit in the last place exceeds 2 pi
TINY = 2.0**-27  # below it sin x rounds to x
MIN_SIZE = 256  # smaller arrays: XLA's sin and cos

# sin r = r + r^3 S(r^2), cos r = 1 - r^2/2 + r^4 C(r^2) on |r| <= pi/4 (1 + 1e-4)
_S = (
    -0.16666666666666666,
    0.00833333333333095,
    -0.00019841269836759208,
    2.755731610272309e-06,
    -2.5051131854976663e-08,
    1.5918128538291273e-10,
)
_C = (
    0.041666666666666664,
    -0.0013888888888887398,
    2.4801587298765916e-05,
    -2.7557317271759593e-07,
    2.0876146260385863e-09,
    -1.1382631027814281e-11,
)


def _horner(coef: tuple[float, ...], z):
    acc = coef[-1]
    for c in coef[-2::-1]:
        acc = acc * z + c
    return acc


def _kernels(x):
    """``(q, sin r, cos r)`` for ``x = k pi/2 + r``, ``q = k mod 4`` (as floats)."""
    # a finite |x| >= HUGE as 0; infinities and NaN go on to NaN (inf - inf below)
    x = jnp.where(jnp.isfinite(x) & (jnp.abs(x) >= HUGE), 0.0, x)
    k = jnp.round(x * TWO_OVER_PI)
    r = x - k * PIO2[0]
    for p in PIO2[1:]:
        r = r - k * p
    # beyond LIMIT the products round and |r| may pass pi/4 by some units of x: again
    k2 = jnp.round(r * TWO_OVER_PI)
    r = (r - k2 * PIO2[0]) - k2 * PIO2[1]
    k = k + k2
    q = k - 4.0 * jnp.floor(0.25 * k)
    z = r * r
    s = r + r * z * _horner(_S, z)
    hz = 0.5 * z
    w = 1.0 - hz
    c = w + (((1.0 - w) - hz) + z * z * _horner(_C, z))  # 1 - hz with its rounding error
    return q, s, c


def sin_kernel(x: Float[Array, "*shape"]) -> Float[Array, "*shape"]:
    """``sin x`` by the polynomial kernel alone (valid for ``|x| <= LIMIT``)."""
    q, s, c = _kernels(x)
    v = jnp.where((q == 0.0) | (q == 2.0), s, c)
    v = jnp.where(q >= 2.0, -v, v)
    return jnp.where(jnp.abs(x) < TINY, x, v)


def cos_kernel(x: Float[Array, "*shape"]) -> Float[Array, "*shape"]:
    """``cos x`` by the polynomial kernel alone (valid for ``|x| <= LIMIT``)."""
    q, s, c = _kernels(x)
    v = jnp.where((q == 0.0) | (q == 2.0), c, s)
    return jnp.where((q == 1.0) | (q == 2.0), -v, v)


def batch_wide(kernel, xla):
    """The function of an array: ``kernel`` for a float64 array of at least ``MIN_SIZE``
    elements (the whole batch under ``vmap``), else ``xla`` (XLA's function, which the caller
    may wrap)."""

    @custom_vmap
    def fn(x):
        if x.dtype != jnp.float64 or x.size < MIN_SIZE:
            return xla(x)
        return kernel(x)

    @fn.def_vmap
    def _batched(axis_size, in_batched, x):
        # the batch axis is part of the array: one choice for all of it
        return fn(x), in_batched[0]

    return fn


sin = batch_wide(sin_kernel, jnp.sin)
cos = batch_wide(cos_kernel, jnp.cos)
