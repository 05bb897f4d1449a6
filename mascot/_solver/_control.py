"""Error norms, acceptance and the next step size, shared by the Rosenbrock and explicit steps.

The error norm is the largest per-agent RMS of `err / (atol + rtol max(|y|, |y_new|))`:
every agent is integrated to the tolerance, however many agents the network has."""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp

from ._base import MAX_STEPS, RUNNING, STEP_COLLAPSE
from ._state import LoopState, finite, flat_worst, where


def scaled(solver, err, y, y_new):
    return tuple(
        e / (solver.atol + solver.rtol * jnp.maximum(jnp.abs(a), jnp.abs(b)))
        for e, a, b in zip(err, y, y_new, strict=True)
    )


def rms(solver, err, y, y_new):
    """Per group, the RMS over each agent's states of the scaled error."""
    return [jnp.sqrt(jnp.mean(q**2, axis=-1)) for q in scaled(solver, err, y, y_new)]


def error_norm(solver, err, y, y_new):
    return jnp.max(jnp.stack([jnp.max(r) for r in rms(solver, err, y, y_new)]))


def explicit_agent_norms(solver, err, err_low, y, y_new):
    """Per group, each agent's norm of an explicit pair's step: DOP853 combines its two
    estimates as `e5^2 / sqrt(e5^2 + 0.01 e3^2)`; a pair without a second estimate
    (`err_low` None) takes the RMS of `rms`."""
    if err_low is None:
        return rms(solver, err, y, y_new)
    combined = []
    for e5, e3 in zip(rms(solver, err, y, y_new), rms(solver, err_low, y, y_new), strict=True):
        den = e5**2 + 0.01 * e3**2
        combined.append(jnp.where(den > 0, e5**2 / jnp.sqrt(den), 0.0))
    return combined


def explicit_norm(solver, err, err_low, y, y_new):
    """The explicit pair's norm: the largest of `explicit_agent_norms`."""
    return jnp.max(
        jnp.stack([jnp.max(r) for r in explicit_agent_norms(solver, err, err_low, y, y_new)])
    )


def step_size(st: LoopState, t_end):
    """The step to try, and whether it was shortened to end at `t_end`."""
    remaining = t_end - st.t
    last = st.h >= remaining * (1 - 1e-12)
    return jnp.where(last, remaining, st.h), last


def control(solver, st: LoopState, h, last, enorm, err, y_new, alpha: float, beta: float = 0.0):
    """Acceptance, the next step size, status and worst component of a step of size `h`
    with error norm `enorm` (`last`: the step was shortened to end at `t_end` or at an
    output time). The new step is `h safety enorm^-alpha`; with `beta > 0` (the explicit
    pairs' PI controller, Hairer's DOPRI5 and DOP853) an accepted step also multiplies by
    `e_prev^beta` (the norm of the last accepted step) and may not grow right after a
    rejection."""
    ok_num = jnp.isfinite(enorm) & finite(y_new)
    accept = ok_num & (enorm <= 1.0)
    e = jnp.maximum(enorm, 1e-10)
    raw = solver.safety * e ** (-alpha)
    if beta:
        raw = jnp.where(accept, raw * st.err_prev**beta, raw)
    factor = jnp.where(ok_num, jnp.clip(raw, solver.min_factor, solver.max_factor), 0.25)
    factor = jnp.where(accept, factor, jnp.minimum(factor, 0.9))
    if beta:
        factor = jnp.where(accept & st.rejected_last, jnp.minimum(factor, 1.0), factor)
    h_next = jnp.where(accept & last, jnp.maximum(st.h, h * factor), h * factor)
    collapse = ~accept & (h_next < 1e-13 * jnp.maximum(1.0, jnp.abs(st.t)))
    steps = st.steps + 1
    status = jnp.where(collapse, STEP_COLLAPSE, st.status)
    status = jnp.where((status == RUNNING) & (steps >= solver.max_steps), MAX_STEPS, status)
    # where the step size is limited: on a rejection, and when the step budget runs out
    # (the component with the largest scaled error of the last step)
    limited = ~accept | (status == MAX_STEPS)
    worst = jnp.where(limited, flat_worst(scaled(solver, err, st.y, st.y)), st.worst)
    return accept, h_next, steps, status, worst


def moved(
    st: LoopState, accept, h, y_new, h_next, steps, status, worst, evals, t_new=None
) -> LoopState:
    """The state after a step attempt (accepted or not); `t_new` (default `t + h`)."""
    t_new = st.t + h if t_new is None else t_new
    return eqx.tree_at(
        lambda q: (
            q.t,
            q.y,
            q.h,
            q.fresh,
            q.t_prev,
            q.y_prev,
            q.f_prev,
            q.steps,
            q.rejected,
            q.rhs_evals,
            q.status,
            q.worst,
        ),
        st,
        (
            jnp.where(accept, t_new, st.t),
            where(accept, y_new, st.y),
            h_next,
            ~accept,
            jnp.where(accept, st.t, st.t_prev),
            where(accept, st.y, st.y_prev),
            where(accept, st.f, st.f_prev),
            steps,
            st.rejected + jnp.where(accept, 0, 1),
            st.rhs_evals + evals,
            status,
            worst,
        ),
    )
