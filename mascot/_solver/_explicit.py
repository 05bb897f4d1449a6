"""One step of an explicit Runge-Kutta pair (``_rk_tableau``), with its error estimate and
Hairer's stiffness test (Solving ODEs I, II.10, and the codes DOPRI5 and DOP853): the last
stage ``k_s`` and ``k_{s+1} = f(t + h, y_new)`` are both at ``t + h``, so

    h |lambda| ~= h ||k_{s+1} - k_s|| / ||y_new - y_s||

(``y_s`` the argument of ``k_s``) estimates the dominant eigenvalue along the step. The pair
is stable up to about ``h |lambda| = tableau.stability`` on the negative real axis.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from ._field import field
from ._linalg import combine
from ._rk_tableau import ExplicitTableau


def _axpy(y, h, weights, ks):
    """``y + h sum_j weights[j] ks[j]`` per group, zero weights skipped (the coefficients are
    constants of the compiled program)."""
    terms = [(float(w), k) for w, k in zip(weights, ks, strict=False) if w != 0.0]
    return tuple(a + h * sum(w * k[g] for w, k in terms) for g, a in enumerate(y))


def _h_lambda(h, f_new, f_s, y_new, y_s):
    num = sum(jnp.sum((p - q) ** 2) for p, q in zip(f_new, f_s, strict=True))
    den = sum(jnp.sum((p - q) ** 2) for p, q in zip(y_new, y_s, strict=True))
    return h * jnp.sqrt(num / jnp.where(den > 0, den, jnp.inf))


def _errors(tab: ExplicitTableau, h, y, ks):
    zeros = tuple(jnp.zeros_like(g) for g in y)
    err = _axpy(zeros, h, tab.e, ks)
    return err, None if tab.e_low is None else _axpy(zeros, h, tab.e_low, ks)


def _unrolled(tab: ExplicitTableau, problem, t, y, f, h):
    a, c = tab.extended()
    s = tab.stages
    ks = [f]
    for i in range(1, s):
        ks.append(field(problem, t + float(c[i]) * h, _axpy(y, h, a[i, :i], ks))[0])
    y_s = _axpy(y, h, a[s - 1, : s - 1], ks)
    y_new = _axpy(y, h, a[s, :s], ks)
    f_new, u_new = field(problem, t + h, y_new)
    err, err_low = _errors(tab, h, y, [*ks, f_new])
    return y_new, err, err_low, f_new, u_new, _h_lambda(h, f_new, ks[-1], y_new, y_s)


def _rolled(tab: ExplicitTableau, problem, t, y, f, h):
    a_ext, c_ext = tab.extended()
    a, c = jnp.asarray(a_ext), jnp.asarray(c_ext)
    s = tab.stages

    def stage(i, carry):
        ks, _ = carry
        yi = tuple(g + h * combine(a[i], k) for g, k in zip(y, ks, strict=True))
        fi, ui = field(problem, t + c[i] * h, yi)
        return tuple(k.at[i].set(v) for k, v in zip(ks, fi, strict=True)), ui

    ks0 = tuple(
        jnp.zeros((s + 1,) + g.shape, g.dtype).at[0].set(fg) for g, fg in zip(y, f, strict=True)
    )
    u0 = tuple(jnp.zeros(g.shape[:-1], g.dtype) for g in y)
    ks, u_new = jax.lax.fori_loop(1, s + 1, stage, (ks0, u0))
    y_new = tuple(g + h * combine(a[s], k) for g, k in zip(y, ks, strict=True))
    y_s = tuple(g + h * combine(a[s - 1], k) for g, k in zip(y, ks, strict=True))
    err = tuple(h * combine(jnp.asarray(tab.e), k) for k in ks)
    err_low = (
        None if tab.e_low is None else tuple(h * combine(jnp.asarray(tab.e_low), k) for k in ks)
    )
    f_new = tuple(k[s] for k in ks)
    h_lambda = _h_lambda(h, f_new, tuple(k[s - 1] for k in ks), y_new, y_s)
    return y_new, err, err_low, f_new, u_new, h_lambda


def attempt(tab: ExplicitTableau, problem, t, y, f, h, *, unroll: bool):
    """One step of size ``h`` from ``(t, y)`` with ``f = f(t, y)``.

    Returns ``(y_new, err, err_low, f_new, u_new, h_lambda)``: the solution, the local error
    estimate (and the second one of a pair that has it, else ``None``), the field and the
    controls at ``(t + h, y_new)`` (the next step's first stage) and the stiffness estimate
    ``h |lambda|``.

    ``unroll`` writes the stages out one by one, with the coefficients as constants (the field
    is traced once and called by every stage; XLA inlines the calls and compiles the field
    ``s`` times); otherwise they run in a rolled loop, which compiles the field once but makes a
    step slower (its dynamic indexing and the combination over all ``s + 1`` stage slots). Measured
    with Dormand-Prince 5(4) on Example 1 (m = 2), whose transient takes some 55,000 explicit
    steps: 0.84 s unrolled against 1.5 s rolled, for about 1 s more compilation."""
    return (_unrolled if unroll else _rolled)(tab, problem, t, y, f, h)


__all__ = ["attempt"]
