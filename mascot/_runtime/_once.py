"""Values that XLA's CPU compiler computes once instead of once per kernel that reads them.

XLA's CPU compiler splits a vectorised field into loop fusions and copies a cheap producer into
every fusion that reads it: each `sin` and `cos` of an agent's model, and a stage's state
`y + h sum_j a_ij k_j` (`_solver._field`). A quotient is not copied, so `kept` writes a value
`x` as `x / (1 + 0 x)`, and `once` rewrites an agent's function with each `sin(x)` as
`kept(sin(x))`. The denominator is exactly 1 for every finite `x` (and NaN where `x` is NaN or
infinite, as `sin(x)` is), so the values are the same up to the fused multiply-adds that XLA
may form differently where the fusions differ; XLA cannot fold the denominator away (`0 x` is
not 0 for `x = inf`). The derivatives go through the same rewrite (`d sin = cos dx` with the
rewritten `cos`), so the Jacobian blocks and the backstepping's nested derivatives share the
values too. Only the CPU backend is rewritten.
"""

from __future__ import annotations

import contextlib
import functools

import equinox as eqx
import jax
import jax.numpy as jnp

try:  # the jaxpr types, public in jax.extend.core (not in every JAX the requirements allow)
    from jax.extend import core

    JAXPR_TYPES = hasattr(core, "Literal") and hasattr(core, "ClosedJaxpr")
except ImportError:  # an older JAX: `once` leaves functions as they are
    JAXPR_TYPES = False


def kept(x):
    """`x` as the quotient `x / (1 + 0 x)`: a value XLA's CPU compiler computes once,
    however many fusions read it (`x` itself elsewhere). Equal to `x` for a finite
    floating `x`; NaN where `x` is infinite (non-finite either way)."""
    if jax.default_backend() != "cpu":
        return x
    return x / (1.0 + 0.0 * x)


@jax.custom_jvp
def _sin(x):
    return kept(jnp.sin(x))


@jax.custom_jvp
def _cos(x):
    return kept(jnp.cos(x))


@_sin.defjvp
def _sin_jvp(primals, tangents):
    (x,), (dx,) = primals, tangents
    return _sin(x), _cos(x) * dx


@_cos.defjvp
def _cos_jvp(primals, tangents):
    (x,), (dx,) = primals, tangents
    return _cos(x), -_sin(x) * dx


_REWRITE = {jax.lax.sin_p: _sin, jax.lax.cos_p: _cos}
_INLINE = ("pjit", "jit", "closed_call")


def _run(jaxpr: core.Jaxpr, consts, *args):
    """Evaluate `jaxpr` with the sines and cosines rewritten (inlining nested `jit`s)."""
    env: dict = {}

    def read(v):
        return v.val if isinstance(v, core.Literal) else env[v]

    env.update(zip(jaxpr.constvars, consts, strict=True))
    env.update(zip(jaxpr.invars, args, strict=True))
    for eqn in jaxpr.eqns:
        invals = [read(v) for v in eqn.invars]
        if eqn.primitive in _REWRITE and not eqn.params.get("accuracy"):
            outvals = [_REWRITE[eqn.primitive](*invals)]
        elif eqn.primitive.name in _INLINE:
            inner = eqn.params.get("jaxpr", eqn.params.get("call_jaxpr"))
            if isinstance(inner, core.ClosedJaxpr):
                outvals = _run(inner.jaxpr, inner.consts, *invals)
            else:
                outvals = _run(inner, (), *invals)
        else:
            params = eqn.primitive.get_bind_params(eqn.params)
            subfuns, params = params if isinstance(params, tuple) else ((), params)  # older JAX
            ctx = getattr(getattr(eqn, "ctx", None), "manager", None)
            with ctx if ctx is not None else contextlib.nullcontext():
                out = eqn.primitive.bind(*subfuns, *invals, **params)
            outvals = out if eqn.primitive.multiple_results else [out]
        env.update(zip(eqn.outvars, outvals, strict=True))
    return [read(v) for v in jaxpr.outvars]


def once(fn):
    """`fn` with each sine and cosine it computes (its derivatives' included) computed once
    by XLA's CPU compiler (see the module docstring). `fn` takes and returns pytrees; its
    arguments other than JAX and NumPy arrays are held fixed (the arrays are traced). The
    rewrite reaches into nested `jit`s; sines inside `cond`, `scan`, `while_loop`,
    custom derivatives or `checkpoint` are left as they are (the same values, computed as
    often as XLA chooses), as are the equations' source names. Elsewhere than on the CPU (or
    with a JAX whose `jax.extend.core` lacks the jaxpr types), `fn` itself."""

    @functools.wraps(fn)
    def wrapped(*args):
        if not JAXPR_TYPES or jax.default_backend() != "cpu":
            return fn(*args)
        dynamic, static = eqx.partition(args, eqx.is_array)
        leaves, tree = jax.tree.flatten(dynamic)
        out_tree = []

        def flat(*xs):
            out = fn(*eqx.combine(jax.tree.unflatten(tree, xs), static))
            out_leaves, treedef = jax.tree.flatten(out)
            out_tree.append(treedef)
            return out_leaves

        closed = jax.make_jaxpr(flat)(*leaves)
        return jax.tree.unflatten(out_tree[0], _run(closed.jaxpr, closed.consts, *leaves))

    return wrapped
