"""The agents of a closed loop stacked in groups that share one structure, and each group's
vectorised field (eqs. (1)-(11)) and per-agent linearisation."""

from __future__ import annotations

import functools

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from ._agent import Agent
from ._design._backstepping import AgentConstants, control
from ._design._constants import BacksteppingDesign
from ._design._layout import StateLayout
from ._runtime._once import once
from ._runtime._xla import client_threads

# A group's field is evaluated in independent pieces of at least this many agents, one per
# thread of the CPU client, which runs independent kernels at once (see `_pieces`).
PIECE_MIN_AGENTS = 1024


class Group(eqx.Module):
    """Agents that share one structure (the same regressor functions and dimensions),
    stacked.

    **Arguments:**

    - `index`: the 0-based agent numbers of the group.
    - `agents`: the agents, every leaf with a leading agent axis.
    - `const`: their design constants, stacked likewise.
    - `layout`: the state layout they share.
    """

    index: tuple[int, ...] = eqx.field(static=True)
    agents: Agent
    const: AgentConstants
    layout: StateLayout = eqx.field(static=True)

    @property
    def idx(self) -> np.ndarray:
        """`index` as an array."""
        return np.asarray(self.index, dtype=np.int64)


def _pieces(k: int) -> list[int]:
    """Where a group of `k` agents is cut into independent pieces for its field: one piece
    per thread of the CPU client, each of at least `PIECE_MIN_AGENTS` agents. The runtime runs
    independent kernels on its threads at once, while one vectorised kernel runs on one
    thread."""
    threads = client_threads() if jax.default_backend() == "cpu" else 1
    pieces = max(1, min(threads, k // PIECE_MIN_AGENTS))
    return [k * j // pieces for j in range(pieces + 1)]


def _agent_field(
    design: BacksteppingDesign,
    layout: StateLayout,
    agent: Agent,
    const: AgentConstants,
    w: Float[Array, " W"],
    t: Float[Array, ""],
    s: Float[Array, ""],
) -> tuple[Float[Array, " W"], Float[Array, ""]]:
    """One agent's `w'` and `u` (eqs. (1)-(11))."""
    sig = control(design, layout, agent.regressor, const, w, t, s)
    xdot = agent.dynamics(w[layout.x], sig.u, t)
    dw = jnp.concatenate([xdot, sig.xi_dot, sig.k_dot, sig.zeta_dot, *sig.theta_hat_dot])
    return dw, sig.u


def agent_rhs(design: BacksteppingDesign, layout: StateLayout, agent, const, w, t, s):
    """`_agent_field` with its sines and cosines computed once (`_runtime._once`)."""
    return once(functools.partial(_agent_field, design, layout))(agent, const, w, t, s)


def group_field(design: BacksteppingDesign, g: Group, w, t, s, rhs=None):
    """`(w', u)` of every agent of `g` at states `w` `(n_g, W)` and inputs `s` `(n_g,)`, in
    `_pieces`. `rhs(layout, agent, const, w, t, s)` is one agent's `(w', u)` (default:
    `agent_rhs` of `design`)."""
    rhs = functools.partial(agent_rhs, design) if rhs is None else rhs
    fn = jax.vmap(lambda a, c, w_, s_, lay=g.layout: rhs(lay, a, c, w_, t, s_))
    cuts = _pieces(w.shape[0])
    if len(cuts) == 2:
        return fn(g.agents, g.const, w, s)
    args = (g.agents, g.const, w, s)
    pieces = [
        fn(*jax.tree.map(lambda a, lo=lo, hi=hi: a[lo:hi], args))
        for lo, hi in zip(cuts[:-1], cuts[1:], strict=True)
    ]
    return tuple(jnp.concatenate(p) for p in zip(*pieces, strict=True))


def group_linearise(design: BacksteppingDesign, g: Group, w, t, s, method: str, rhs=None):
    """`(w', u, df/dw, df/dt, df/ds)` of every agent of `g`, its input `s_i` held fixed
    (`rhs` as for `group_field`).

    `method="autodiff"` differentiates the agent's field (forward mode);
    `method="finite_difference"` takes one-sided differences, all `W + 1` perturbed
    evaluations of an agent batched into one call."""
    rhs = functools.partial(agent_rhs, design) if rhs is None else rhs
    if method == "autodiff":

        def one(a, c, w_, s_, lay=g.layout):
            def f(w__, t_, s__):
                dw, u = rhs(lay, a, c, w__, t_, s__)
                return dw, (dw, u)

            (jw, jt, js), (dw, u) = jax.jacfwd(f, argnums=(0, 1, 2), has_aux=True)(w_, t, s_)
            return dw, u, jw, jt, js

    elif method == "finite_difference":

        def one(a, c, w_, s_, lay=g.layout):
            size = w_.shape[0]
            root_eps = jnp.sqrt(jnp.finfo(w_.dtype).eps)
            dwv = root_eps * jnp.maximum(jnp.abs(w_), 1.0)
            dt = root_eps * jnp.maximum(jnp.abs(t), 1.0)
            ds = root_eps * jnp.maximum(jnp.abs(s_), 1.0)
            ws = jnp.concatenate([w_[None], w_[None] + jnp.diag(dwv), w_[None], w_[None]], axis=0)
            tv = jnp.full(size + 3, t).at[size + 1].add(dt)
            sv = jnp.full(size + 3, s_).at[size + 2].add(ds)
            fv, uv = jax.vmap(lambda ww, tt, ss: rhs(lay, a, c, ww, tt, ss))(ws, tv, sv)
            jw = ((fv[1 : size + 1] - fv[0]) / dwv[:, None]).T
            jt = (fv[size + 1] - fv[0]) / dt
            js = (fv[size + 2] - fv[0]) / ds
            return fv[0], uv[0], jw, jt, js

    else:
        raise ValueError(f"method must be 'autodiff' or 'finite_difference': {method!r}")
    return jax.vmap(one)(g.agents, g.const, w, s)


__all__ = ["Group", "agent_rhs", "group_field", "group_linearise"]
