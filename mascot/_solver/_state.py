"""The state an integration carries from one step to the next, and its start."""

from __future__ import annotations

from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float, Int

from ._base import RUNNING


class LoopState(eqx.Module):
    """Everything the integration carries from one step to the next.

    After an accepted step the new point is due (`fresh = False`): the next iteration
    evaluates the vector field, its Jacobian blocks and `df/dt` there (unless an explicit step
    brought the field and the controls along, `f_known`), records the peaks and fills the
    output times of the step just taken (cubic Hermite on `[t_prev, t]`)."""

    t: Float[Array, ""]
    y: tuple[Array, ...]
    h: Float[Array, ""]
    fresh: Array  # bool: (t, y) has been evaluated and recorded
    f_known: Array  # bool: f and u at (t, y) came with the explicit step that reached it
    stiff: Array  # bool: the Rosenbrock method takes the next step (else Dormand-Prince)
    stiff_count: Int[Array, ""]  # towards a switch: see AutoSwitch
    calm_count: Int[Array, ""]  # explicit phase: accepted steps in a row below the threshold
    u: tuple[Array, ...]  # the controls at (t, y)
    jac_age: Int[Array, ""]  # accepted steps since jac and f_t were evaluated
    f: tuple[Array, ...]
    jac: tuple[Array, ...]
    f_t: tuple[Array, ...]
    f_s: tuple[Array, ...]  # df_i/ds_i
    t_prev: Float[Array, ""]
    y_prev: tuple[Array, ...]
    f_prev: tuple[Array, ...]
    steps: Int[Array, ""]
    rejected: Int[Array, ""]
    rhs_evals: Int[Array, ""]
    jac_evals: Int[Array, ""]
    explicit_steps: Int[Array, ""]
    switches: Int[Array, ""]
    status: Int[Array, ""]
    worst: Int[Array, ""]  # flat index of the worst component at the last failure
    ts: Float[Array, " T"]
    saved: tuple[Array, ...]
    saved_upto: Int[Array, ""]  # number of output times filled
    t_out: Float[Array, ""]  # the next output time after t (inf after the last)
    err_prev: Float[Array, ""]  # explicit phase: error norm of the last accepted step
    rejected_last: Array  # bool: the last step attempt was rejected
    probe: tuple[Array, ...]  # implicit phase: power iteration for the dominant eigenvalue
    peak_u: tuple[Array, ...]
    peak_x: tuple[Array, ...]
    energy: tuple[Array, ...]  # int u^2 dt up to t_u (trapezoidal over the evaluated points)
    t_u: Float[Array, ""]  # the time of the controls `u`
    events: Any = ()  # the field's discrete state (`AbstractField.initial_events`)


def finite(tree) -> Array:
    return jnp.all(jnp.stack([jnp.all(jnp.isfinite(a)) for a in jax.tree.leaves(tree)]))


def flat_worst(tree) -> Array:
    """Flat index (over the concatenated groups) of the largest |entry|, NaN counting as inf."""
    flat = jnp.concatenate([jnp.ravel(a) for a in jax.tree.leaves(tree)])
    flat = jnp.where(jnp.isnan(flat), jnp.inf, jnp.abs(flat))
    return jnp.argmax(flat)


def initial_state(layouts, t0, y0, ts, *, stiff: bool = True, events: Any = ()) -> LoopState:
    """The loop state at `(t0, y0)`; the first iteration evaluates the vector field.
    `stiff=False` starts with the explicit method (`AutoSwitch`).

    Every leaf is strongly typed, so that the state a round of steps returns has the same
    types as the initial one and one compilation serves the whole run. The leaves are built in
    NumPy (`host_initial_state`) and transferred: built by JAX operations one by one, each new
    shape would compile a small program."""
    return jax.device_put(host_initial_state(layouts, t0, y0, ts, stiff=stiff, events=events))


def host_initial_state(layouts, t0, y0, ts, *, stiff: bool = True, events: Any = ()) -> LoopState:
    """`initial_state` with NumPy arrays for its leaves (an ensemble stacks its members'
    states on the host); `events` is the field's initial discrete state."""
    ts = np.asarray(ts)
    dtype = ts.dtype
    y0 = tuple(np.asarray(a) for a in y0)

    def full(shape, value):
        return np.full(shape, value, dtype)

    def scalar(value):
        return np.asarray(value, dtype)

    def count(value=0):
        return np.asarray(value, np.int64)

    zeros = tuple(np.zeros_like(a) for a in y0)
    state = LoopState(
        t=scalar(t0),
        y=y0,
        h=scalar(-1.0),  # chosen once f(t0, y0) is known
        fresh=np.asarray(False),
        f_known=np.asarray(False),
        stiff=np.asarray(bool(stiff)),
        stiff_count=count(),
        calm_count=count(),
        u=tuple(full(a.shape[:-1], 0.0) for a in y0),
        jac_age=count(10**9),
        f=zeros,
        jac=tuple(np.zeros(a.shape + a.shape[-1:], a.dtype) for a in y0),
        f_t=zeros,
        f_s=zeros,
        t_prev=scalar(t0),
        y_prev=y0,
        f_prev=zeros,
        steps=count(),
        rejected=count(),
        rhs_evals=count(),
        jac_evals=count(),
        explicit_steps=count(),
        switches=count(),
        status=count(RUNNING),
        worst=count(-1),
        ts=ts,
        saved=tuple(full((ts.shape[0],) + a.shape, np.nan) for a in y0),
        saved_upto=count(),
        t_out=scalar(np.inf),
        err_prev=scalar(1e-4),
        rejected_last=np.asarray(False),
        probe=tuple(np.ones_like(a) for a in y0),
        peak_u=tuple(full(a.shape[:-1], 0.0) for a in y0),
        peak_x=tuple(
            full(a.shape[:-1] + (lay.m,), 0.0) for a, lay in zip(y0, layouts, strict=True)
        ),
        energy=tuple(full(a.shape[:-1], 0.0) for a in y0),
        t_u=scalar(t0),
        events=events,
    )
    return state


def where(pred, a, b):
    return jax.tree.map(lambda x, y: jnp.where(pred, x, y), a, b)


def unfinished(st: LoopState, t_end) -> Array:
    """Whether `advance` has work left: running, and short of `t_end` or with the field at
    the last accepted point not yet evaluated (the output times up to it not yet filled)."""
    return (st.status == RUNNING) & ((st.t < t_end) | ~st.fresh)


def unfinished_on_host(st: LoopState, t_end: float) -> bool:
    """`unfinished` read on the host, by transfers only: as JAX operations (or one small
    compiled program) it would compile while the run's second loop compiles."""
    status, t, fresh = jax.device_get((st.status, st.t, st.fresh))
    return int(status) == RUNNING and (float(t) < t_end or not bool(fresh))
