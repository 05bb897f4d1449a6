"""The general design (every gain unknown), eqs. (3)-(9), derived with SymPy for any order `m`.

`backstepping` differentiates the nested virtual controls exactly: the adaptive laws `k_q'`,
`theta_hat_q'`, `zeta_q'` and the generator's `xi_q'` enter `varpi_{l-1}` as expressions in the
state, so the derivatives of `alpha_l` contain second derivatives of `alpha_{l-1}`, and so on.
`agent_controller` lambdifies it for one agent with the design constants left symbolic (one
derivation serves every choice of them); `benchmarks.references.network` lambdifies it with
numbers for a whole network.
"""

from __future__ import annotations

import functools
import time
from collections.abc import Sequence
from typing import NamedTuple

import numpy as np


class Symbols(NamedTuple):
    """The state, time and inputs of one agent as SymPy symbols."""

    x: tuple
    xi: tuple
    zeta: tuple
    k: tuple
    th: list  # th[l-1]: the l - 1 + p entries of theta_hat_l
    t: object
    s: object
    gamma: object


def symbols(m: int, p: int, **assumptions) -> Symbols:
    """Symbols `x1..xm`, `xi1..`, `zeta1..`, `k1..`, `th{l}_{j}`, `t`, `s`, `gamma`."""
    import sympy as sp

    def row(name: str, count: int) -> tuple:
        return tuple(sp.Symbol(f"{name}{j}", **assumptions) for j in range(1, count + 1))

    th = [row(f"th{l}_", l - 1 + p) for l in range(1, m + 1)]
    t, s, gamma = (sp.Symbol(name, **assumptions) for name in ("t", "s", "gamma"))
    return Symbols(row("x", m), row("xi", m), row("zeta", m), row("k", m), th, t, s, gamma)


def backstepping(sym: Symbols, phis, c, mu, rho, lam, eps, nonroot) -> dict:
    """The controller's signals as expressions.

    **Arguments:**

    - `sym`: the symbols (from `symbols`).
    - `phis`: `phi_1 .. phi_m`, lists of `p` expressions in `sym.x`.
    - `c`, `mu`, `rho`, `lam`: `m` numbers or symbols each.
    - `eps`: `epsilon(t)` as an expression in `sym.t`.
    - `nonroot`: 1 for an agent with neighbours, 0 for the root, or a symbol.

    **Returns:** a dict of lists: `z`, `alpha` (`alpha[m-1] = u`), `v`, `phibar`
    (`phibar[0] = phi_1`), `eta` (`eta[0] = 1`), `varpi` (m-1), `k_dot`, `theta_hat_dot`,
    `zeta_dot`, `xi_dot`, `dalpha_dx` (`dalpha_dx[l-1] = d alpha_l / d x_{1..l}`).
    """
    import sympy as sp

    x, xi, zeta, k, th, t, s, gam = sym
    m, p = len(x), len(phis[0])

    def N(kk):
        return kk**2 * sp.cos(kk)

    xid = [nonroot * xi[q + 1] for q in range(m - 1)]
    xid.append(nonroot * (gam * s - sum(lam[q] * xi[q] for q in range(m))))
    out = {key: [] for key in ("z", "alpha", "v", "phibar", "eta", "varpi", "dalpha_dx")}
    kd, zd, thd = [], [], []
    alpha = None
    for l in range(1, m + 1):
        if l == 1:
            z = x[0] - xi[0]
            phibar = list(phis[0])
            eta = sp.Integer(1)
            varpi = xid[0]
        else:
            a = alpha
            dadx = [sp.diff(a, x[q]) for q in range(l - 1)]
            varpi = sp.diff(a, t)
            for q in range(l - 1):
                varpi += sp.diff(a, k[q]) * kd[q] + sp.diff(a, zeta[q]) * zd[q]
                varpi += sum(sp.diff(a, th[q][j]) * thd[q][j] for j in range(len(th[q])))
            for q in range(l):
                varpi += sp.diff(a, xi[q]) * xid[q]
            z = x[l - 1] - a
            phil = [
                phis[l - 1][j] - sum(dadx[q] * phis[q][j] for q in range(l - 1)) for j in range(p)
            ]
            phibar = [dadx[q] * x[q + 1] for q in range(l - 1)] + phil
            eta = sp.sqrt(1 + sum(d**2 for d in dadx))
            out["varpi"].append(varpi)
            out["dalpha_dx"].append(dadx)
        robust = sp.tanh(eta * z / eps)
        v = c[l - 1] * z + sum(a_ * b_ for a_, b_ in zip(th[l - 1], phibar, strict=True))
        v += zeta[l - 1] * eta * robust - varpi
        kd.append(v * z)
        zd.append(mu[l - 1] * eta * z * robust)
        thd.append([rho[l - 1] * f * z for f in phibar])
        alpha = N(k[l - 1]) * v
        for key, val in (("z", z), ("alpha", alpha), ("v", v), ("phibar", phibar), ("eta", eta)):
            out[key].append(val)
    out.update(k_dot=kd, zeta_dot=zd, theta_hat_dot=thd, xi_dot=xid)
    return out


# -- one agent, symbolic constants --------------------------------------------------------------

_SIGNALS = ("z", "alpha", "v", "phibar", "eta", "varpi", "k_dot", "theta_hat_dot", "zeta_dot")


def x_symbols(m: int) -> tuple:
    """The SymPy symbols `x1..xm` in which `agent_controller`'s regressors are written."""
    return symbols(m, 1).x


def _phi_key(m: int, p: int, phi_exprs) -> tuple:
    import sympy as sp

    if len(phi_exprs) != m:
        raise ValueError(f"need {m} regressors, got {len(phi_exprs)}")
    key = []
    for entry in phi_exprs:
        if isinstance(entry, (list, tuple, np.ndarray)):
            row = tuple(sp.sympify(e) for e in entry)
        else:
            row = (sp.sympify(entry),)
        if len(row) != p:
            raise ValueError(f"each regressor must have {p} entries, got {len(row)}")
        allowed = set(x_symbols(len(key) + 1))
        stray = set().union(*(e.free_symbols for e in row)) - allowed
        if stray:
            raise ValueError(
                f"phi_{len(key) + 1} may use only x1..x{len(key) + 1} (plain SymPy symbols); "
                f"got {sorted(map(str, stray))}"
            )
        key.append(row)
    return tuple(key)


class AgentController:
    """One agent's lambdified controller (see `agent_controller`).

    Call it as `ctrl(x, xi, k, theta_hat, zeta, t, s, c, mu, rho, lam, gamma)` with
    `x, xi, k, zeta, c, mu, rho, lam` of shape (m,) and `theta_hat` a sequence of `m` arrays
    (`theta_hat[l-1]` of `l - 1 + p` entries). It returns the dict of `backstepping` as arrays,
    with `u = alpha[m-1]` added; `phibar`, `theta_hat_dot` and `dalpha_dx` are lists of arrays.
    """

    def __init__(self, m: int, p: int, is_root: bool, func, derive_seconds: float):
        self.m, self.p, self.is_root = m, p, is_root
        self._func = func
        self.derive_seconds = derive_seconds  # derivation and lambdify

    def __call__(self, x, xi, k, theta_hat, zeta, t, s, c, mu, rho, lam, gamma) -> dict:
        m, p = self.m, self.p
        vec = lambda a: np.atleast_1d(np.asarray(a, dtype=float)).tolist()  # noqa: E731
        th_flat = []
        for ell in range(m):
            th = vec(theta_hat[ell])
            if len(th) != ell + p:
                raise ValueError(f"theta_hat[{ell}] must have length {ell + p}")
            th_flat += th
        args = vec(x) + vec(xi) + vec(k) + th_flat + vec(zeta) + [float(t), float(s)]
        args += vec(c) + vec(mu) + vec(rho) + vec(lam) + [float(gamma)]
        flat = np.array([float(np.real(o)) for o in self._func(*args)], dtype=float)
        pos = 0

        def take(n):
            nonlocal pos
            pos += n
            return flat[pos - n : pos].copy()

        rows = {"phibar": m, "theta_hat_dot": m}
        sizes = {"varpi": m - 1}
        out = {}
        for key in (*_SIGNALS, "xi_dot"):
            if key in rows:
                out[key] = [take(ell + p) for ell in range(m)]
            else:
                out[key] = take(sizes.get(key, m))
        out["dalpha_dx"] = [take(ell) for ell in range(1, m)]
        out["u"] = float(out["alpha"][-1])
        return out


def agent_controller(m: int, p: int, phi_exprs: Sequence, is_root: bool = False):
    """Derive the general design for one agent of order `m` with symbolic constants.

    **Arguments:**

    - `m`, `p`: the order and the number of unknown parameters.
    - `phi_exprs`: `m` entries; entry `l-1` is `phi_l` in the symbols `x1..xl` of `x_symbols`
      (one expression if `p = 1`, else a list of `p`).
    - `is_root`: the root agent, whose `xi' = 0`.

    **Returns:** an `AgentController`, cached per `(m, p, phi_exprs, is_root)`. `epsilon(t) =
    exp(-t/20)`.
    """
    return _derive(int(m), int(p), _phi_key(int(m), int(p), phi_exprs), bool(is_root))


@functools.cache
def _derive(m: int, p: int, phi_key: tuple, is_root: bool) -> AgentController:
    import sympy as sp

    start = time.perf_counter()
    sym = symbols(m, p)
    c, mu, rho, lam = (
        tuple(sp.Symbol(f"{n}{j}") for j in range(1, m + 1)) for n in ("c", "mu", "rho", "lam")
    )
    eps = sp.exp(-sp.Rational(1, 20) * sym.t)
    out = backstepping(sym, [list(row) for row in phi_key], c, mu, rho, lam, eps, int(not is_root))
    outputs = [e for key in (*_SIGNALS, "xi_dot") for e in _flat(out[key])]
    outputs += [e for row in out["dalpha_dx"] for e in row]
    args = [*sym.x, *sym.xi, *sym.k, *[e for row in sym.th for e in row], *sym.zeta, sym.t, sym.s]
    args += [*c, *mu, *rho, *lam, sym.gamma]
    func = sp.lambdify(args, outputs, modules="numpy", cse=True)
    return AgentController(m, p, is_root, func, time.perf_counter() - start)


def _flat(items: list) -> list:
    return [e for item in items for e in (item if isinstance(item, list) else [item])]
