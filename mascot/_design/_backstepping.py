"""Controller synthesis of the paper, eqs. (3)-(11), for any order `m` by automatic
differentiation.

Step 1 (eqs. (3)-(6)): `z_1 = x_1 - xi_1`, `alpha_1 = N(k_1) v_1` with
`v_1 = c_1 z_1 + theta_hat_1^T phi_1 + Delta_1 - xi'_1`, `Delta_1 = zeta_1 tanh(z_1/eps)`.

Step `l >= 2` (eqs. (9)-(11)): `z_l = x_l - alpha_{l-1}`,
`alpha_l = N(k_l) (c_l z_l + theta_hat_l^T phibar_l + Delta_l - varpi_{l-1})` where
`varpi_{l-1}` is the part of `d alpha_{l-1}/dt` that the agent can compute (derivatives along
`k', theta_hat', zeta', xi'` and explicit `t`), `phibar_l` collects the unknown part, and
`Delta_l = zeta_l eta_l tanh(eta_l z_l / eps)`.

Every partial derivative of `alpha_{l-1}` comes from one `jax.linearize` of the level below,
evaluated along the drift direction (for `varpi`) and along `x_q` (for `phibar` and
`eta`); nesting these gives the derivatives of any order that deep backstepping needs.

Known-gain leading steps (`known_gains`, Example 1; see docs/algorithm.md): a step whose gain
`g_l` is known and that carries no uncertainty (`phi_l = 0`, `tau_l = 0`) uses
`alpha_l = -(c_l z_l + Delta_l - varpi_{l-1}) / g_l` with `Delta_l = zeta_l tanh(z_l/eps)`;
it has no `k_l` and no `theta_hat_l`, and its known dynamics `x'_l = g_l x_{l+1}` enter the
next step's `varpi` instead of its `phibar`.

The known-gain baseline (`BacksteppingDesign(controller="known_gains")`): the same design given
each agent's true gains (`AgentConstants.g`), `alpha_l = -v_l / g_l` at every adaptive step
instead of `N(k_l) v_l`, with no `k` state; `v_l`, `phibar_l`, `varpi_{l-1}` and the
`theta_hat`, `zeta` laws are unchanged.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from .._agent import AbstractRegressor
from .._errors import DesignError
from .._reference import xi_dot
from ._constants import BacksteppingDesign
from ._layout import StateLayout

# Up to this order the derivatives of alpha_{l-1} along the few directions of step l are taken
# one direction at a time, so that XLA fuses them with the rest of the vector field. The
# program grows like m! that way, so higher orders batch the directions (`jax.vmap`), which
# bounds the compile time.
UNROLL_MAX_ORDER = 3


class AgentConstants(eqx.Module):
    """One agent's numeric design data, stacked along a leading axis for vectorisation.

    `g` is the agent's true gains `g_{i,1..m}`, given to the known-gain baseline only
    (`controller = "known_gains"`); None for the paper's controller, which never sees them."""

    c: Float[Array, " m"]
    mu: Float[Array, " m"]
    rho: Float[Array, " m"]
    lam: Float[Array, " m"]
    gamma: Float[Array, ""]
    is_root: Float[Array, ""]
    g: Float[Array, " m"] | None = None


class ControlSignals(eqx.Module):
    """What one agent's controller computes at one instant (all 1-based step `l` at index
    `l-1`). `u = alpha[m-1]`."""

    u: Float[Array, ""]
    z: Float[Array, " m"]
    alpha: Float[Array, " m"]
    k_dot: Float[Array, " m_unknown"]
    zeta_dot: Float[Array, " m"]
    theta_hat_dot: tuple[Float[Array, " _"], ...]
    xi_dot: Float[Array, " m"]


class _Context(eqx.Module):
    design: BacksteppingDesign
    layout: StateLayout = eqx.field(static=True)
    regressor: AbstractRegressor
    const: AgentConstants
    s: Float[Array, ""]


def _level(ctx: _Context, w, t, l: int):
    """`alpha_l` and every step's laws up to `l` (a dict of lists), at state `w`."""
    lay, d, cst = ctx.layout, ctx.design, ctx.const
    x, xi, k, zeta = w[lay.x], w[lay.xi], w[lay.k], w[lay.zeta]
    inv_eps = d.epsilon.reciprocal(t)
    xid = xi_dot(xi, ctx.s, cst.lam, cst.gamma, cst.is_root)
    unknown = l > lay.known
    if l == 1:
        info = {"z": [], "alpha": [], "k_dot": [], "zeta_dot": [], "theta_hat_dot": []}
        z = x[0] - xi[0]
        varpi = xid[0]
        phibar = ctx.regressor(1, x[:1]) if unknown else None
        eta = jnp.ones((), w.dtype)
    else:
        alpha_prev, lin, info = jax.linearize(
            lambda w_, t_: _level(ctx, w_, t_, l - 1), w, t, has_aux=True
        )
        drift = _drift(ctx, w, xid, info, l - 1)
        uncertain = [q for q in range(1, l) if q > lay.known]
        eye = jnp.eye(w.shape[0], dtype=w.dtype)
        tan_w = [drift] + [eye[q - 1] for q in uncertain]
        tan_t = [jnp.ones((), w.dtype)] + [jnp.zeros((), w.dtype)] * len(uncertain)
        if lay.m <= UNROLL_MAX_ORDER:
            derivs = jnp.stack([lin(tw, tt) for tw, tt in zip(tan_w, tan_t, strict=True)])
        else:
            derivs = jax.vmap(lin)(jnp.stack(tan_w), jnp.stack(tan_t))
        varpi, da_dx = derivs[0], derivs[1:]
        z = x[l - 1] - alpha_prev
        if unknown:
            phi_l = ctx.regressor(l, x[:l])
            for j, q in enumerate(uncertain):
                phi_l = phi_l - da_dx[j] * ctx.regressor(q, x[:q])
            phibar = jnp.concatenate([da_dx * x[np.asarray(uncertain, dtype=int)], phi_l])
            eta = jnp.sqrt(1.0 + jnp.sum(da_dx**2))
        else:
            eta = jnp.ones((), w.dtype)
    robust = jnp.tanh(eta * z * inv_eps)
    delta = zeta[l - 1] * eta * robust
    info = {key: list(val) for key, val in info.items()}
    info["z"].append(z)
    info["zeta_dot"].append(cst.mu[l - 1] * eta * z * robust)
    if unknown:
        theta_hat = w[lay.theta(l)]
        v = cst.c[l - 1] * z + jnp.sum(theta_hat * phibar) + delta - varpi
        if lay.nussbaum:
            alpha = d.nussbaum(k[l - 1 - lay.known]) * v
            info["k_dot"].append(v * z)
        else:  # the known-gain baseline: the true gain in place of the Nussbaum search
            alpha = -v / cst.g[l - 1]
        info["theta_hat_dot"].append(cst.rho[l - 1] * phibar * z)
    else:
        alpha = -(cst.c[l - 1] * z + delta - varpi) / d.known_gains[l - 1]
    info["alpha"].append(alpha)
    return alpha, info


def _drift(ctx: _Context, w, xid, info, upto: int):
    """The direction in state space along which `alpha_upto` changes in a way the agent can
    compute: `xi'`, the adaptive laws of steps `<= upto` and the known dynamics
    `x'_q = g_q x_{q+1}` of known-gain steps."""
    lay = ctx.layout
    zero = jnp.zeros((), w.dtype)
    # assembled in layout order (x, xi, k, zeta, theta_hat) as one concatenation
    x_part = [
        ctx.design.known_gains[q - 1] * w[q] if q <= min(upto, lay.known) else zero
        for q in range(1, lay.m + 1)
    ]
    n_adaptive = max(upto - lay.known, 0) if lay.nussbaum else 0
    k_part = [info["k_dot"][j] for j in range(n_adaptive)]
    k_part += [zero] * (len(lay.k_steps) - n_adaptive)
    zeta_part = [info["zeta_dot"][q - 1] if q <= upto else zero for q in range(1, lay.m + 1)]
    theta_part = [
        info["theta_hat_dot"][q - lay.known - 1]
        if q <= upto
        else jnp.zeros(lay.theta_dim(q), w.dtype)
        for q in lay.unknown_steps
    ]
    scalars = jnp.stack(x_part + [xid[q] for q in range(lay.m)] + k_part + zeta_part)
    return jnp.concatenate([scalars, *theta_part])


def control(
    design: BacksteppingDesign,
    layout: StateLayout,
    regressor: AbstractRegressor,
    const: AgentConstants,
    w: Float[Array, " W"],
    t: Float[Array, ""],
    s: Float[Array, ""],
) -> ControlSignals:
    """One agent's controller (eqs. (2)-(11)): a function of its own closed-loop state `w`
    (plant state `x` and controller states `xi, k, zeta, theta_hat`), the time `t` and the
    single number it hears, `s = sum_j a_ij y_j`. Nothing else about the neighbours enters.
    The known-gain baseline also reads the agent's own gains `const.g`; its `k_dot` is empty."""
    if layout.nussbaum != design.uses_nussbaum:
        raise DesignError(
            f"the layout (nussbaum={layout.nussbaum}) does not match the design's controller "
            f"{design.controller!r}"
        )
    if not layout.nussbaum and const.g is None:
        raise DesignError("the known_gains controller needs the agent's gains (AgentConstants.g)")
    ctx = _Context(design, layout, regressor, const, s)
    u, info = _level(ctx, w, t, layout.m)
    xi = w[layout.xi]
    return ControlSignals(
        u=u,
        z=jnp.stack(info["z"]),
        alpha=jnp.stack(info["alpha"]),
        k_dot=jnp.stack(info["k_dot"]) if info["k_dot"] else jnp.zeros((0,), w.dtype),
        zeta_dot=jnp.stack(info["zeta_dot"]),
        theta_hat_dot=tuple(info["theta_hat_dot"]),
        xi_dot=xi_dot(xi, s, const.lam, const.gamma, const.is_root),
    )
