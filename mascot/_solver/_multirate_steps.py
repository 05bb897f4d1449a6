"""The compiled pieces of a `Multirate` run: the coarse step for every agent (explicit or
Rosenbrock), each agent's error, the part of the network integrated again, and the peaks."""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ._control import explicit_agent_norms, rms
from ._field import field
from ._forcing import Forced, Forcing
from ._loop import advance
from ._state import host_initial_state


def agent_errors(solver, err, err_low, y, y_new) -> jax.Array:
    """Each agent's error norm of a coarse explicit step of `solver` (a `Multirate`), in agent
    order: the pair's norm (`_control.explicit_agent_norms`) over `fine`'s explicit tolerance;
    non-finite as inf."""
    norms = explicit_agent_norms(solver.fine, err, err_low, y, y_new)
    e = jnp.concatenate([jnp.ravel(r) for r in norms]) / solver.fine.explicit_tolerance
    return _infinite_where_not_finite(e, y_new)


def _infinite_where_not_finite(e, y_new):
    """`e` with inf for an agent whose new state is not finite (or whose estimate is not: a
    NaN estimate fails every comparison, and the pair's combination maps it to 0)."""
    ok = jnp.concatenate([jnp.all(jnp.isfinite(a), axis=-1) for a in y_new])
    return jnp.where(ok & jnp.isfinite(e), e, jnp.inf)


@eqx.filter_jit
def evaluate_field(problem, t, y):
    """`(f, u)` at `(t, y)`."""
    return field(problem, t, y)


@eqx.filter_jit
def coarse_step(problem, solver, t, y, f, h, unroll: bool):
    """One coarse step of size `h` for every agent: `(y_new, errors, f_new, u_new)` with each
    agent's error norm (`agent_errors`, agent order) and the field and controls at
    `(t + h, y_new)` (the pair evaluates them for its error estimate)."""
    y_new, err, err_low, f_new, u_new, _ = solver.fine.pair.attempt(
        problem, t, y, f, h, unroll=unroll
    )
    return y_new, agent_errors(solver, err, err_low, y, y_new), f_new, u_new


class _Point(eqx.Module):
    """The point a coarse Rosenbrock step starts from (the fields of a `LoopState` that
    `RosenbrockW.attempt` reads)."""

    t: jax.Array
    y: tuple
    f: tuple
    jac: tuple
    f_t: tuple
    f_s: tuple


@eqx.filter_jit
def coarse_rosenbrock(problem, solver, t, y, h):
    """One coarse step of `fine`'s Rosenbrock method for every agent (the per-agent blocks and
    the neighbour coupling as in a single-rate run): `(y_new, errors, f_new, u_new)` as
    `coarse_step`'s."""
    ros = solver.implicit
    f, _, jac, f_t, f_s = problem.linearise(t, y, ros.jacobian)
    consts = ros.init(problem)
    point = _Point(t=t, y=y, f=f, jac=jac, f_t=f_t, f_s=f_s)
    y_new, err = ros.attempt(problem, consts, point, h)
    e = jnp.concatenate([jnp.ravel(r) for r in rms(ros, err, y, y_new)])
    f_new, u_new = field(problem, t + h, y_new)
    return y_new, _infinite_where_not_finite(e, y_new), f_new, u_new


def hermite_coefficients(h, x0, f0, x1, f1):
    """The cubic Hermite interpolant through `(x0, f0)` and `(x1, f1)` a step `h` apart, as
    coefficients of `1, theta, theta^2, theta^3` (last axis)."""
    d = x1 - x0
    return jnp.stack([x0, h * f0, 3 * d - h * (2 * f0 + f1), -2 * d + h * (f0 + f1)], axis=-1)


def part_state(layouts, t, w, h, stiff):
    """The loop state of a part that starts at `(t, w)` with step `h` (traceable; no output
    times: the part's point at the end of the coarse step is its output)."""
    shapes = (np.zeros(w.shape, np.float64),)
    base = jax.tree.map(jnp.asarray, host_initial_state(layouts, 0.0, shapes, np.array([np.inf])))
    return eqx.tree_at(
        lambda q: (q.t, q.y, q.t_prev, q.y_prev, q.h, q.stiff),
        base,
        (t, (w,), t, (w,), h, stiff),
    )


@eqx.filter_jit
def fine_part(problem, solver, idx, links, t, h, y0, f0, y1, f1, h_part, stiff, peak_u, peak_x):
    """Integrate the agents `idx` again over `[t, t + h]` with `solver.fine`, their neighbours
    outside the part interpolated between the coarse step's ends `(y0, f0)` and `(y1, f1)`
    (one group: `y0`, `y1` are `(n, W)`, `f0`, `f1` the fields there).

    **Returns:** the network's state at `t + h` with the part's rows replaced, the field and
    controls there, the part's final loop state, and the peaks (agent order) with the part's
    steps taken in.
    """
    coef = hermite_coefficients(h, y0[:, 0], f0[0][:, 0], y1[:, 0], f1[0][:, 0])
    # the part's own rows zeroed, not subtracted after the sums: their coarse values may be
    # anything, inf and NaN included
    outside = jnp.ones(coef.shape[0], bool).at[idx].set(False)
    coef = jnp.where(outside[:, None], coef, 0.0)
    forcing_coef = jax.vmap(problem.neighbour_sum, in_axes=1, out_axes=1)(coef)[idx]  # (K, 4)
    part = Forced(problem.subset(idx, links), Forcing(forcing_coef, t, h))
    st = part_state(part.layouts, t, y0[idx], h_part, stiff)
    st = advance(part, solver.fine, st, t + h)
    merged = y1.at[idx].set(st.y[0])
    f_new, u_new = field(problem, t + h, (merged,))
    peak_u = peak_u.at[idx].max(st.peak_u[0])
    peak_x = peak_x.at[idx].max(st.peak_x[0])
    return merged, f_new, u_new, st, peak_u, peak_x


@eqx.filter_jit
def peaks(problem, peak_u, peak_x, y, u):
    """The running peaks of `|u|` and `|x|` (agent order) with the point `(y, u)`."""
    layout = problem.layouts[0]
    x = problem.scatter([a[:, : layout.m] for a in y])
    return jnp.maximum(peak_u, jnp.abs(problem.scatter(list(u)))), jnp.maximum(peak_x, jnp.abs(x))


__all__ = ["agent_errors", "coarse_rosenbrock", "coarse_step", "fine_part", "peaks"]
