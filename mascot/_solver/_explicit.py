"""The explicit Runge-Kutta pair that integrates the non-stiff phases of a run.

Dormand & Prince (1980), order 5 with an embedded order-4 solution, 7 stages, the last of
which is ``f(t + h, y_new)`` (first same as last: it is the next step's first stage). Hairer,
Norsett & Wanner (Solving ODEs I, II.5, Table 5.2) give the coefficients used here; the
stiffness test is theirs as well (II.10 and the code DOPRI5): after a step,

    h |lambda| ~= h ||k_7 - k_6|| / ||y_new - y_6||,

two evaluations at the same time ``t + h``, estimates the dominant eigenvalue along the step;
the method's stability region ends near ``h |lambda| = 3.3`` on the negative real axis.
"""

from __future__ import annotations

from fractions import Fraction as F

import jax
import jax.numpy as jnp
import numpy as np

from ._linalg import combine

NAME = "DOPRI5"
ORDER, EMBEDDED_ORDER = 5, 4

# Butcher tableau, rows i = 1..6 of a (row 0 is empty), exact fractions.
_A = (
    (F(1, 5),),
    (F(3, 40), F(9, 40)),
    (F(44, 45), F(-56, 15), F(32, 9)),
    (F(19372, 6561), F(-25360, 2187), F(64448, 6561), F(-212, 729)),
    (F(9017, 3168), F(-355, 33), F(46732, 5247), F(49, 176), F(-5103, 18656)),
    (F(35, 384), F(0), F(500, 1113), F(125, 192), F(-2187, 6784), F(11, 84)),
)
_B = _A[-1] + (F(0),)  # the 5th-order weights; stage 7 is evaluated at y_new
_BHAT = (
    F(5179, 57600),
    F(0),
    F(7571, 16695),
    F(393, 640),
    F(-92097, 339200),
    F(187, 2100),
    F(1, 40),
)


def butcher() -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``(a, b, bhat, c)`` of the 7 stages as float arrays (``a`` strictly lower)."""
    a = np.zeros((7, 7))
    for i, row in enumerate(_A, start=1):
        a[i, : len(row)] = [float(x) for x in row]
    c = np.array([float(sum(r)) for r in ((F(0),), *_A)])
    return a, np.array([float(x) for x in _B]), np.array([float(x) for x in _BHAT]), c


_a, _b, _bhat, _c = butcher()


def _axpy(y, h, weights, ks):
    """``y + h sum_j weights[j] ks[j]`` per group, zero weights skipped (the coefficients are
    constants of the compiled program)."""
    terms = [(float(w), k) for w, k in zip(weights, ks, strict=False) if w != 0.0]
    return tuple(a + h * sum(w * k[g] for w, k in terms) for g, a in enumerate(y))


def _h_lambda(h, f7, f6, y7, y6):
    """Hairer's estimate of ``h |lambda|`` from two stages at the same time."""
    num = sum(jnp.sum((p - q) ** 2) for p, q in zip(f7, f6, strict=True))
    den = sum(jnp.sum((p - q) ** 2) for p, q in zip(y7, y6, strict=True))
    return h * jnp.sqrt(num / jnp.where(den > 0, den, jnp.inf))


def _unrolled(problem, t, y, f, h):
    ks = [f]
    for i in range(1, 6):
        ks.append(problem.rhs(t + float(_c[i]) * h, _axpy(y, h, _a[i, :i], ks)))
    y6 = _axpy(y, h, _a[5, :5], ks)  # stage 6 is at t + h, like stage 7
    y_new = _axpy(y, h, _a[6, :6], ks)  # the last row of a is b
    f_new, u_new = problem.rhs_and_control(t + h, y_new)
    err = _axpy(tuple(jnp.zeros_like(g) for g in y), h, _b - _bhat, [*ks, f_new])
    return y_new, err, f_new, u_new, _h_lambda(h, f_new, ks[5], y_new, y6)


def _rolled(problem, t, y, f, h):
    a, c = jnp.asarray(_a), jnp.asarray(_c)

    def stage(i, carry):
        ks, _ = carry
        yi = tuple(g + h * combine(a[i], k) for g, k in zip(y, ks, strict=True))
        fi, ui = problem.rhs_and_control(t + c[i] * h, yi)
        return tuple(k.at[i].set(v) for k, v in zip(ks, fi, strict=True)), ui

    ks0 = tuple(
        jnp.zeros((7,) + g.shape, g.dtype).at[0].set(fg) for g, fg in zip(y, f, strict=True)
    )
    u0 = tuple(jnp.zeros(g.shape[:-1], g.dtype) for g in y)
    ks, u_new = jax.lax.fori_loop(1, 7, stage, (ks0, u0))
    y_new = tuple(g + h * combine(a[6], k) for g, k in zip(y, ks, strict=True))
    y6 = tuple(g + h * combine(a[5], k) for g, k in zip(y, ks, strict=True))
    err = tuple(h * combine(jnp.asarray(_b - _bhat), k) for k in ks)
    f_new = tuple(k[6] for k in ks)
    return y_new, err, f_new, u_new, _h_lambda(h, f_new, tuple(k[5] for k in ks), y_new, y6)


def attempt(problem, t, y, f, h, *, unroll: bool):
    """One Dormand-Prince step of size ``h`` from ``(t, y)`` with ``f = f(t, y)``.

    Returns ``(y_new, err, f_new, u_new, h_lambda)``: the 5th-order solution, the local error
    estimate ``y_new - yhat_new``, the field and the controls at ``(t + h, y_new)`` (the next
    step's first stage) and the stiffness estimate ``h |lambda|``.

    ``unroll`` traces the six new stages one by one, with the coefficients as constants;
    otherwise they run in a rolled loop, which compiles the field once instead of six times
    but makes a step slower (its dynamic indexing). Measured: Example 1 (m = 2), whose
    transient takes some 55,000 explicit steps, 0.84 s unrolled against 1.5 s rolled for
    about 1 s more compilation; the third-order network 7 s more compilation unrolled."""
    return (_unrolled if unroll else _rolled)(problem, t, y, f, h)


__all__ = ["attempt", "butcher", "NAME", "ORDER", "EMBEDDED_ORDER"]
