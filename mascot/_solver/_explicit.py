"""An explicit Runge-Kutta pair (`_rk_tableau`) as a step of a run: `ExplicitRK`, with its
error estimate and Hairer's stiffness test (Solving ODEs I, II.10, and the codes DOPRI5 and
DOP853): the last stage `k_s` and `k_{s+1} = f(t + h, y_new)` are both at `t + h`, so

    h |lambda| ~= h ||k_{s+1} - k_s|| / ||y_new - y_s||

(`y_s` the argument of `k_s`) estimates the dominant eigenvalue along the step. The pair is
stable up to about `h |lambda| = tableau.stability` on the negative real axis.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp

from ._control import control, explicit_norm, moved, step_size
from ._field import field
from ._linalg import combine
from ._rk_tableau import ExplicitTableau
from ._state import LoopState, where


def _axpy(y, h, weights, ks):
    """`y + h sum_j weights[j] ks[j]` per group, zero weights skipped (the coefficients are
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
    """One step of the pair `tab` of size `h` from `(t, y)` with `f = f(t, y)`.

    **Returns:** `(y_new, err, err_low, f_new, u_new, h_lambda)`: the solution, the local error
    estimate (and the second one of a pair that has it, else None), the field and the controls
    at `(t + h, y_new)` (the next step's first stage) and the stiffness estimate `h |lambda|`.

    `unroll` writes the stages out one by one, with the coefficients as constants (the field
    is traced once and called by every stage; XLA inlines the calls and compiles the field `s`
    times); otherwise they run in a rolled loop, which compiles the field once and indexes the
    stages dynamically."""
    return (_unrolled if unroll else _rolled)(tab, problem, t, y, f, h)


class ExplicitRK(eqx.Module):
    """The steps of an explicit pair, controlled by a Rosenbrock solver's error norm and
    step-size controller.

    **Arguments:**

    - `tableau`: the pair.
    - `tolerance`: the steps are controlled to this fraction of the tolerances.
    - `unroll`: unrolled stages (True), a rolled loop (False) or by the order (None: unrolled
      up to m = 2).
    """

    tableau: ExplicitTableau = eqx.field(static=True)
    tolerance: float
    unroll: bool | None = None

    def unrolled(self, layouts) -> bool:
        """Whether the stages are unrolled for agents of these layouts."""
        if self.unroll is not None:
            return self.unroll
        return max(lay.m for lay in layouts) <= 2

    def attempt(self, problem, t, y, f, h, *, unroll: bool):
        """The module's `attempt` with this pair."""
        return attempt(self.tableau, problem, t, y, f, h, unroll=unroll)

    def take_step(self, problem, norm, unroll: bool, st: LoopState, t_end):
        """A controlled step attempt from the refreshed state `st`, ending at the next output
        time inside it (the output is then the step's own solution, not an interpolant over a
        long high-order step); `norm` (a `RosenbrockW`) gives the tolerances and the
        controller's limits.

        **Returns:** `(new, accept, h_lambda)`: the loop state after the attempt (the field and
        the controls at the new point carried along), whether it was accepted, and the
        stiffness estimate `h |lambda|`.
        """
        rk = self.tableau
        h, last = step_size(st, t_end)
        inside = (st.t_out > st.t) & (st.t_out < st.t + h)
        t_new = jnp.where(inside, st.t_out, st.t + h)
        h, last = jnp.where(inside, st.t_out - st.t, h), last | inside
        y_new, err, err_low, f_new, u_new, h_lambda = self.attempt(
            problem, st.t, st.y, st.f, h, unroll=unroll
        )
        enorm = explicit_norm(norm, err, err_low, st.y, y_new) / self.tolerance
        accept, h_next, steps, status, worst = control(
            norm, st, h, last, enorm, err, y_new, rk.alpha, rk.beta
        )
        new = moved(st, accept, h, y_new, h_next, steps, status, worst, rk.stages, t_new)
        new = eqx.tree_at(
            lambda q: (q.f, q.u, q.f_known, q.explicit_steps, q.err_prev, q.rejected_last),
            new,
            (
                where(accept, f_new, st.f),
                where(accept, u_new, st.u),
                accept,
                st.explicit_steps + 1,
                jnp.where(accept, jnp.maximum(enorm, 1e-4), st.err_prev),
                ~accept,
            ),
        )
        return new, accept, h_lambda


__all__ = ["ExplicitRK", "attempt"]
