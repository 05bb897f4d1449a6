"""A new point of the integration: the vector field, the Jacobian blocks and `df/dt` there
(the starting step at the first point), the peaks of the states and the controls, and the
output times the step just taken passed (cubic Hermite on `[t_prev, t]`)."""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp

from ._base import NON_FINITE
from ._state import LoopState, finite, flat_worst, where


def hermite(theta, h, y0, f0, y1, f1):
    """The cubic Hermite interpolant through `(y0, f0)` and `(y1, f1)` a step `h`
    apart, at the fraction `theta` of the step."""
    h00 = (1 + 2 * theta) * (1 - theta) ** 2
    h10 = theta * (1 - theta) ** 2
    h01 = theta**2 * (3 - 2 * theta)
    h11 = theta**2 * (theta - 1)
    return jax.tree.map(
        lambda a, fa, b, fb: h00 * a + h10 * h * fa + h01 * b + h11 * h * fb, y0, f0, y1, f1
    )


def starting_step(solver, y, f, t, t_end):
    """Hairer, Norsett & Wanner I, II.4, first part: `0.01 ||y|| / ||f||` in the error
    norm's scaling, within `[1e-10, t_end - t]`."""
    sc = tuple(solver.atol + solver.rtol * jnp.abs(a) for a in y)
    d0 = jnp.max(jnp.stack([jnp.max(jnp.abs(a) / q) for a, q in zip(y, sc, strict=True)]))
    d1 = jnp.max(jnp.stack([jnp.max(jnp.abs(a) / q) for a, q in zip(f, sc, strict=True)]))
    h0 = jnp.where((d0 > 1e-5) & (d1 > 1e-5), 0.01 * d0 / d1, 1e-6)
    return jnp.clip(h0, 1e-10, jnp.maximum(t_end - t, 1e-10))


def evaluate(problem, solver, st: LoopState, t_end, *, jacobian: bool = True) -> LoopState:
    """Evaluate the point `(st.t, st.y)` if it is due (`st.fresh` False) and record the
    peaks; the output times are `fill`'s. `solver` is the `RosenbrockW` whose
    tolerances, Jacobian method and reuse (`jacobian_every`) apply. `jacobian=False` (a
    loop of explicit steps) evaluates the field alone and leaves the blocks due."""
    due = ~st.fresh
    due_jac = due & ~st.f_known & (st.jac_age >= solver.jacobian_every)
    if not jacobian:
        due_jac = jnp.zeros_like(due_jac)

    first = st.h < 0

    def checked(f, u, jac, f_t, f_s):
        """A new evaluation, its finiteness, the step size and the worst component."""
        ok = finite((f, jac, f_t, f_s))
        h0 = starting_step(solver, st.y, f, st.t, t_end)
        worst = jnp.where(ok, st.worst, flat_worst((f, f_t)))
        return f, u, jac, f_t, f_s, ok, jnp.where(first, h0, st.h), worst

    def linearised():
        return checked(*problem.linearise(st.t, st.y, solver.jacobian))

    def field_only():
        return checked(*problem.rhs_and_control(st.t, st.y), st.jac, st.f_t, st.f_s)

    def kept():  # the point was evaluated already (a rejected step, or an explicit one)
        return st.f, st.u, st.jac, st.f_t, st.f_s, jnp.asarray(True), st.h, st.worst

    # with fresh blocks at every step (the default) the field alone is never due: one
    # branch less to compile (an explicit step brings the field along)
    otherwise = (
        kept
        if solver.jacobian_every == 1 and jacobian
        else lambda: jax.lax.cond(due & ~st.f_known, field_only, kept)
    )
    if jacobian:
        f, u, jac, f_t, f_s, ok, h, worst = jax.lax.cond(due_jac, linearised, otherwise)
    else:
        f, u, jac, f_t, f_s, ok, h, worst = otherwise()
    peak_x = tuple(
        jnp.maximum(p, jnp.abs(a[..., : p.shape[-1]])) for p, a in zip(st.peak_x, st.y, strict=True)
    )
    peak_u = tuple(jnp.maximum(p, jnp.abs(a)) for p, a in zip(st.peak_u, u, strict=True))
    # int u^2 dt by the trapezoidal rule over the evaluated points (the controls are
    # continuous between points, and an event's left and right values are both evaluated)
    span = jnp.where(due, st.t - st.t_u, 0.0)
    energy = tuple(
        e + 0.5 * span * (a**2 + b**2) for e, a, b in zip(st.energy, st.u, u, strict=True)
    )
    return eqx.tree_at(
        lambda q: (
            q.fresh,
            q.f_known,
            q.u,
            q.f,
            q.jac,
            q.f_t,
            q.f_s,
            q.h,
            q.status,
            q.worst,
            q.peak_u,
            q.peak_x,
            q.energy,
            q.t_u,
            q.rhs_evals,
            q.jac_evals,
            q.jac_age,
        ),
        st,
        (
            jnp.asarray(True),
            jnp.asarray(False),
            u,
            f,
            jac,
            f_t,
            f_s,
            h,
            jnp.where(ok, st.status, NON_FINITE),
            worst,
            peak_u,
            peak_x,
            energy,
            jnp.where(due, st.t, st.t_u),
            st.rhs_evals + (due & ~st.f_known),
            st.jac_evals + due_jac,
            jnp.where(due_jac, 1, st.jac_age + due),
        ),
    )


def pending(st: LoopState, upto, strict: bool = False) -> jax.Array:
    """Whether output time `upto` is due: inside the range, passed by `st.t` (`strict`:
    before `st.t`), and the last evaluation finite."""
    n_out = st.ts.shape[0]
    nxt = st.ts[jnp.minimum(upto, n_out - 1)]
    passed = nxt < st.t if strict else nxt <= st.t
    return (upto < n_out) & passed & (st.status != NON_FINITE)


def output(st: LoopState, upto, first):
    """The solution at output time `upto`, inside the last step `[t_prev, t]` (at the
    first point, `first`, the state itself)."""
    f_prev = where(first, st.f, st.f_prev)
    span = jnp.where(first, 1.0, st.t - st.t_prev)
    theta = jnp.where(first, 1.0, (st.ts[upto] - st.t_prev) / span)
    return hermite(theta, span, st.y_prev, f_prev, st.y, st.f)


def next_output(st: LoopState, upto) -> jax.Array:
    """The output time `upto` (the next one to fill), inf after the last."""
    n_out = st.ts.shape[0]
    return jnp.where(upto < n_out, st.ts[jnp.minimum(upto, n_out - 1)], jnp.inf)


def fill(st: LoopState, first, strict: bool = False) -> LoopState:
    """Fill the output times that the last step passed (`first`: the state is the initial
    point, evaluated just now; `strict`: those before `st.t` only, the one at `st.t` left to
    the next fill)."""

    def body(carry):
        upto, saved = carry
        val = output(st, upto, first)
        return upto + 1, tuple(b.at[upto].set(v) for b, v in zip(saved, val, strict=True))

    upto, saved = jax.lax.while_loop(
        lambda carry: pending(st, carry[0], strict), body, (st.saved_upto, st.saved)
    )
    return eqx.tree_at(
        lambda q: (q.saved, q.saved_upto, q.t_out), st, (saved, upto, next_output(st, upto))
    )


def refresh(problem, solver, st: LoopState, t_end, *, jacobian: bool = True) -> LoopState:
    """`evaluate` the new point and `fill` the output times up to it."""
    return fill(evaluate(problem, solver, st, t_end, jacobian=jacobian), st.h < 0)


def fill_members(st: LoopState, first, go, strict: bool = False) -> LoopState:
    """`fill` for a batch of members (every leaf with a leading member axis), for the members
    `go` only (`strict` as for `fill`). One member's output a time, written by a scatter into
    the batch's output buffer: inside a vectorised member loop the buffer would be copied
    (selected) for every member at every iteration."""
    members = jnp.arange(go.shape[0])
    due = jax.vmap(lambda q, upto: pending(q, upto, strict))

    def body(carry):
        upto, saved = carry
        now = go & due(st, upto)
        val = jax.vmap(output)(st, jnp.minimum(upto, st.ts.shape[1] - 1), first)
        at = jnp.where(now, upto, st.ts.shape[1])  # out of range: dropped
        saved = tuple(
            b.at[members, at].set(v, mode="drop") for b, v in zip(saved, val, strict=True)
        )
        return upto + now, saved

    upto, saved = jax.lax.while_loop(
        lambda carry: jnp.any(go & due(st, carry[0])), body, (st.saved_upto, st.saved)
    )
    return eqx.tree_at(
        lambda q: (q.saved, q.saved_upto, q.t_out),
        st,
        (saved, upto, jax.vmap(next_output)(st, upto)),
    )
