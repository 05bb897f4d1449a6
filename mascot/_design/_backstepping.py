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

Known-gain leading steps (`known_gains`, docs/algorithm.md section 5, Example 1): a step whose gain
`g_l` is known and that carries no uncertainty (`phi_l = 0`, `tau_l = 0`) uses
`alpha_l = -(c_l z_l + Delta_l - varpi_{l-1}) / g_l` with `Delta_l = zeta_l tanh(z_l/eps)`;
it has no `k_l` and no `theta_hat_l`, and its known dynamics `x'_l = g_l x_{l+1}` enter the
next step's `varpi` instead of its `phibar`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from .._agent import AbstractRegressor
from .._epsilon import EPSILON_KINDS, AbstractEpsilon, ExponentialDecay
from .._errors import DesignError, MascotError
from .._keypath import Fail, check_keys, check_number, fail_with, join, show
from .._nussbaum import NUSSBAUM_KINDS, AbstractNussbaum, SquaredCosine
from .._reference import xi_dot
from ._layout import StateLayout


def _step_constants(name: str, value, m: int | None) -> tuple[float, ...]:
    arr = np.atleast_1d(np.asarray(value, dtype=float)) if _numeric(value) else None
    if arr is None or arr.ndim != 1:
        raise DesignError(f"{name} must be a positive number or a list of them, got {value!r}")
    for l, v in enumerate(arr, start=1):
        if not (math.isfinite(v) and v > 0):
            raise DesignError(f"{name}_{l} = {v} must be a positive finite number")
    if m is not None and arr.size not in (1, m):
        raise DesignError(f"{name} has {arr.size} entries; give 1 (all steps) or m = {m}")
    return tuple(float(v) for v in arr)


def _numeric(value) -> bool:
    try:
        np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        return False
    return True


_KEYS = ("c", "mu", "rho", "known_gains", "nussbaum", "epsilon")


def _strategy(value: Any, path: str, kinds: Mapping[str, type], base: type, fail: Fail) -> Any:
    """A Nussbaum function or epsilon schedule: None (the default, the first of `kinds`), an
    instance of `base`, a kind name or a table `{kind = ..., <parameter> = ...}`."""
    if value is None:
        return next(iter(kinds.values()))()
    if isinstance(value, base):
        return value
    if isinstance(value, str):
        value = {"kind": value}
    if not isinstance(value, dict) or "kind" not in value:
        fail(path, f"must be a kind name or a table with kind = one of {', '.join(kinds)}")
    kind = value["kind"]
    if kind not in kinds:
        fail(join(path, "kind"), f"unknown kind {show(kind)}; one of {', '.join(kinds)}")
    params = {k: v for k, v in value.items() if k != "kind"}
    cls = kinds[kind]
    check_keys(params, ("kind", *cls.__dataclass_fields__), path, fail)
    for k, v in params.items():
        check_number(v, join(path, k), fail, positive=True)
    try:
        return cls(**params)
    except MascotError as err:
        fail(path, str(err))


# Up to this order the derivatives of alpha_{l-1} along the few directions of step l are taken
# one direction at a time, so that XLA fuses them with the rest of the vector field. The
# program grows like m! that way, so higher orders batch the directions (`jax.vmap`), which
# bounds the compile time.
UNROLL_MAX_ORDER = 3


class BacksteppingDesign(eqx.Module):
    """The design constants of eqs. (3)-(11), shared by all agents.

    `c`, `mu`, `rho` (the paper's `c_{i,l}`, `mu_{i,l}`, `varrho_{i,l}`) are positive,
    one value for all steps or one per step. `nussbaum` is `N` (default `k^2 cos k`);
    `epsilon` the smoothing schedule (default `exp(-0.05 t)`); `known_gains` the gains of
    leading steps that are known and carry no uncertainty (Example 1 uses `(1.0,)`).
    """

    c: tuple[float, ...] = eqx.field(static=True)
    mu: tuple[float, ...] = eqx.field(static=True)
    rho: tuple[float, ...] = eqx.field(static=True)
    nussbaum: AbstractNussbaum
    epsilon: AbstractEpsilon
    known_gains: tuple[float, ...] = eqx.field(static=True)

    def __init__(
        self,
        c=1.0,
        mu=1.0,
        rho=1.0,
        *,
        nussbaum: AbstractNussbaum | None = None,
        epsilon: AbstractEpsilon | None = None,
        known_gains: Sequence[float] = (),
    ):
        self.c = _step_constants("c", c, None)
        self.mu = _step_constants("mu", mu, None)
        self.rho = _step_constants("rho", rho, None)
        self.nussbaum = SquaredCosine() if nussbaum is None else nussbaum
        self.epsilon = ExponentialDecay() if epsilon is None else epsilon
        if not isinstance(self.nussbaum, AbstractNussbaum):
            raise DesignError(
                f"nussbaum must be an AbstractNussbaum, got {type(self.nussbaum).__name__}"
            )
        if not isinstance(self.epsilon, AbstractEpsilon):
            raise DesignError(
                f"epsilon must be an AbstractEpsilon, got {type(self.epsilon).__name__}"
            )
        gains = tuple(known_gains)
        for l, g in enumerate(gains, start=1):
            if not (isinstance(g, int | float) and math.isfinite(g) and g != 0):
                raise DesignError(f"known_gains[{l - 1}] (g_{l}) must be finite and nonzero: {g!r}")
        self.known_gains = tuple(float(g) for g in gains)

    def per_step(self, m: int) -> dict[str, np.ndarray]:
        """`c`, `mu`, `rho` broadcast to `m` steps (DesignError on a length mismatch)."""
        out = {}
        for name in ("c", "mu", "rho"):
            vals = getattr(self, name)
            if len(vals) not in (1, m):
                raise DesignError(f"{name} has {len(vals)} entries; the agents have order m = {m}")
            out[name] = np.broadcast_to(np.asarray(vals), (m,)).copy()
        if len(self.known_gains) >= m:
            raise DesignError(
                f"known_gains has {len(self.known_gains)} entries; at most m - 1 = {m - 1} leading "
                "steps can be known (the last step always adapts with a Nussbaum gain)"
            )
        return out

    def layout(self, m: int, p: int) -> StateLayout:
        return StateLayout(m=m, p=p, known=len(self.known_gains))

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], *, m: int | None = None) -> BacksteppingDesign:
        """Builds a design from a table such as [`BacksteppingDesign.to_dict`][] writes.

        **Arguments:**

        - `data`: `c`, `mu`, `rho` (lists of positive numbers, one for all steps or one per
          step; default 1), `known_gains` (nonzero numbers), `nussbaum` and `epsilon` (a kind
          name, a table `{kind = ..., <parameter> = ...}`, or the object itself).
        - `m`: the agents' order, if known: then the lengths are checked against it.

        A bad value raises [`mascot.DesignError`][] whose message starts with its key path in
        `data`, e.g. `c[0]: must be > 0, got 0.0`.
        """
        fail = fail_with(DesignError)
        check_keys(data, _KEYS, "", fail)
        vals = {}
        for key in ("c", "mu", "rho"):
            value = data.get(key, [1.0])
            value = list(value) if isinstance(value, list | tuple) else [value]
            for q, v in enumerate(value):
                check_number(v, f"{key}[{q}]", fail, positive=True)
            vals[key] = [float(v) for v in value]
        for key, v in vals.items():
            if m is not None and len(v) not in (1, m):
                fail(key, f"has {len(v)} entries; give 1 (all steps) or m = {m}")
        known = list(data.get("known_gains", []))
        for k, g in enumerate(known):
            if check_number(g, f"known_gains[{k}]", fail) == 0:
                fail(f"known_gains[{k}]", "must be nonzero (a gain of 0 cannot be known)")
        if m is not None and len(known) >= m:
            fail(
                "known_gains",
                f"has {len(known)} entries; at most m - 1 = {m - 1} leading steps can have a "
                "known gain (the last step always adapts with a Nussbaum gain)",
            )
        epsilon = _strategy(data.get("epsilon"), "epsilon", EPSILON_KINDS, AbstractEpsilon, fail)
        nussbaum = _strategy(
            data.get("nussbaum"), "nussbaum", NUSSBAUM_KINDS, AbstractNussbaum, fail
        )
        try:
            return cls(
                vals["c"],
                vals["mu"],
                vals["rho"],
                known_gains=known,
                nussbaum=nussbaum,
                epsilon=epsilon,
            )
        except DesignError as err:
            fail("", str(err))

    def to_dict(self) -> dict:
        """The constants as plain data (lists, numbers, kind tables); the inverse of
        [`BacksteppingDesign.from_dict`][]."""
        return {
            "c": list(self.c),
            "mu": list(self.mu),
            "rho": list(self.rho),
            "known_gains": list(self.known_gains),
            "nussbaum": self.nussbaum.to_dict(),
            "epsilon": self.epsilon.to_dict(),
        }


class AgentConstants(eqx.Module):
    """One agent's numeric design data, stacked along a leading axis for vectorisation."""

    c: Float[Array, " m"]
    mu: Float[Array, " m"]
    rho: Float[Array, " m"]
    lam: Float[Array, " m"]
    gamma: Float[Array, ""]
    is_root: Float[Array, ""]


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
        alpha = d.nussbaum(k[l - 1 - lay.known]) * v
        info["k_dot"].append(v * z)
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
    n_adaptive = max(upto - lay.known, 0)
    k_part = [info["k_dot"][j] for j in range(n_adaptive)]
    k_part += [zero] * (lay.m - lay.known - n_adaptive)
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
    single number it hears, `s = sum_j a_ij y_j`. Nothing else about the neighbours enters."""
    ctx = _Context(design, layout, regressor, const, s)
    u, info = _level(ctx, w, t, layout.m)
    xi = w[layout.xi]
    return ControlSignals(
        u=u,
        z=jnp.stack(info["z"]),
        alpha=jnp.stack(info["alpha"]),
        k_dot=jnp.stack(info["k_dot"]),
        zeta_dot=jnp.stack(info["zeta_dot"]),
        theta_hat_dot=tuple(info["theta_hat_dot"]),
        xi_dot=xi_dot(xi, s, const.lam, const.gamma, const.is_root),
    )
