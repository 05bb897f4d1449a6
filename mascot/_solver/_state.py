"""The state an integration carries from one step to the next, and its start."""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
from jaxtyping import Array, Float, Int

from ._base import RUNNING


class LoopState(eqx.Module):
    """Everything the integration carries from one step to the next.

    After an accepted step the new point is due (``fresh = False``): the next iteration
    evaluates the vector field, its Jacobian blocks and ``df/dt`` there (unless an explicit step
    brought the field and the controls along, ``f_known``), records the peaks and fills the
    output times of the step just taken (cubic Hermite on ``[t_prev, t]``)."""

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


def finite(tree) -> Array:
    return jnp.all(jnp.stack([jnp.all(jnp.isfinite(a)) for a in jax.tree.leaves(tree)]))


def flat_worst(tree) -> Array:
    """Flat index (over the concatenated groups) of the largest |entry|, NaN counting as inf."""
    flat = jnp.concatenate([jnp.ravel(a) for a in jax.tree.leaves(tree)])
    flat = jnp.where(jnp.isnan(flat), jnp.inf, jnp.abs(flat))
    return jnp.argmax(flat)


def initial_state(layouts, t0, y0, ts, *, stiff: bool = True) -> LoopState:
    """The loop state at ``(t0, y0)``; the first iteration evaluates the vector field.
    ``stiff=False`` starts with the explicit method (:class:`AutoSwitch`).

    Every leaf is strongly typed, so that the state a round of steps returns has the same
    types as the initial one and one compilation serves the whole run."""
    dtype = ts.dtype
    zeros = tuple(jnp.zeros_like(a) for a in y0)
    jac = tuple(jnp.zeros(a.shape + a.shape[-1:], a.dtype) for a in y0)
    saved = tuple(jnp.full((ts.shape[0],) + a.shape, jnp.nan, dtype) for a in y0)
    return jax.tree.map(
        lambda a: jnp.array(a, dtype=a.dtype),
        LoopState(
            t=jnp.asarray(t0, dtype),
            y=y0,
            h=jnp.asarray(-1.0, dtype),  # chosen once f(t0, y0) is known
            fresh=jnp.asarray(False),
            f_known=jnp.asarray(False),
            stiff=jnp.asarray(bool(stiff)),
            stiff_count=jnp.asarray(0),
            calm_count=jnp.asarray(0),
            u=tuple(jnp.zeros(a.shape[:-1], dtype) for a in y0),
            jac_age=jnp.asarray(10**9),
            f=zeros,
            jac=jac,
            f_t=zeros,
            f_s=zeros,
            t_prev=jnp.asarray(t0, dtype),
            y_prev=y0,
            f_prev=zeros,
            steps=jnp.asarray(0),
            rejected=jnp.asarray(0),
            rhs_evals=jnp.asarray(0),
            jac_evals=jnp.asarray(0),
            explicit_steps=jnp.asarray(0),
            switches=jnp.asarray(0),
            status=jnp.asarray(RUNNING),
            worst=jnp.asarray(-1),
            ts=ts,
            saved=saved,
            saved_upto=jnp.asarray(0),
            t_out=jnp.asarray(jnp.inf, dtype),
            err_prev=jnp.asarray(1e-4, dtype),
            rejected_last=jnp.asarray(False),
            probe=tuple(jnp.ones_like(a) for a in y0),
            peak_u=tuple(jnp.zeros(a.shape[:-1], dtype) for a in y0),
            peak_x=tuple(
                jnp.zeros(a.shape[:-1] + (lay.m,), dtype)
                for a, lay in zip(y0, layouts, strict=True)
            ),
        ),
    )


def where(pred, a, b):
    return jax.tree.map(lambda x, y: jnp.where(pred, x, y), a, b)


def unfinished(st: LoopState, t_end) -> Array:
    """Whether ``advance`` has work left: running, and short of ``t_end`` or with the field at
    the last accepted point not yet evaluated (the output times up to it not yet filled)."""
    return (st.status == RUNNING) & ((st.t < t_end) | ~st.fresh)
