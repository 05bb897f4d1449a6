"""The closed-loop network: every number it needs (`Problem`) and its right-hand side.

Per-agent state order (`W` entries per agent, agents stacked one after another):

    x_1..x_m, xi_1..xi_m, k_{r+1}..k_m, theta_hat_{r+1}, ..., theta_hat_m, zeta_1..zeta_m

with `r` the number of known-gain leading steps (Example 1: `r = 1`) and `theta_hat_l` of
`l - 1 - r + p` entries. `Problem.names` names every entry the way mascot does (`x_1`, `xi_2`,
`k_1`, `zeta_2`, `theta_hat_2[1]`), so that states can be mapped.

Each right-hand side takes `y` of shape `(n W,)` or `(n W, K)` (`K` states at once, for SciPy's
`vectorized=True`). Order 2 uses the controller by hand (`benchmarks.references.m2`), higher
orders the SymPy derivation (`benchmarks.references.symbolic`) with the numbers substituted.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable

import numpy as np

from . import agents, m2, symbolic


@dataclasses.dataclass
class Problem:
    """Every number of a closed loop of `n` agents of order `m` (one row per agent)."""

    name: str
    kind: str  # one of agents.KINDS
    n: int
    m: int
    p: int
    known: int  # leading known-gain steps (0 or, for Example 1, 1)
    known_gain: float  # g_1 of a known first step
    A: np.ndarray  # (n, n), A[i, j] = a_ij
    gains: np.ndarray  # (n, m)
    theta: np.ndarray  # (n, p)
    tau_amp: np.ndarray  # (n, m): tau_{i,l}(t) = amp sin(freq t + phase)
    tau_freq: np.ndarray
    tau_phase: np.ndarray
    c: np.ndarray  # (m,)
    mu: np.ndarray
    rho: np.ndarray
    lam: np.ndarray  # (n, m)
    gamma: np.ndarray  # (n,)
    nonroot: np.ndarray  # (n,) 1.0 for agents with neighbours, 0.0 for the root
    eps_rate: float
    eps_scale: float
    t1: float
    x0: np.ndarray  # (n, m)
    xi0: np.ndarray  # (n, m), a root's row is [gamma, 0, ...]

    @property
    def theta_dims(self) -> list[int]:
        """Entries of `theta_hat_l` for each adaptive step `l`."""
        return [l - 1 - self.known + self.p for l in range(self.known + 1, self.m + 1)]

    @property
    def W(self) -> int:
        """State entries per agent."""
        return 3 * self.m + (self.m - self.known) + sum(self.theta_dims)

    @property
    def size(self) -> int:
        """State entries of the network."""
        return self.n * self.W

    def names(self) -> list[str]:
        """The names of one agent's state entries, in order."""
        m = self.m
        out = [f"x_{l}" for l in range(1, m + 1)]
        out += [f"xi_{l}" for l in range(1, m + 1)]
        out += [f"k_{l}" for l in range(self.known + 1, m + 1)]
        for l, q in zip(range(self.known + 1, m + 1), self.theta_dims, strict=True):
            out += [f"theta_hat_{l}[{j}]" for j in range(1, q + 1)]
        out += [f"zeta_{l}" for l in range(1, m + 1)]
        return out

    def y0(self) -> np.ndarray:
        """Initial state: plant and reference as given, every adaptive state zero."""
        Y = np.zeros((self.n, self.W))
        Y[:, : self.m] = self.x0
        Y[:, self.m : 2 * self.m] = self.xi0
        return Y.reshape(-1)

    def x1_index(self) -> np.ndarray:
        """Flat indices of the outputs `x_{i,1}`."""
        return np.arange(self.n) * self.W


@dataclasses.dataclass
class SympyController:
    """A lambdified controller: `fn(*args) -> [u, zeta'..., k'..., theta_hat'...]`."""

    m: int
    p: int
    args: list  # argument symbols, in order
    outputs: int
    fn_numpy: Callable
    fn_jax: Callable
    derive_seconds: float
    operations: int  # common subexpressions in the generated code


_SYMPY_CACHE: dict = {}


def sympy_controller(P: Problem) -> SympyController:
    """The general design for `P`'s regressors and numbers, derived symbolically (cached)."""
    key = (P.kind, P.m, P.p, *(tuple(v) for v in (P.c, P.mu, P.rho, P.lam[0])))
    key += (P.eps_rate, P.eps_scale)
    if key in _SYMPY_CACHE:
        return _SYMPY_CACHE[key]
    if P.known:
        raise ValueError("the SymPy derivation covers the general design (no known gains)")
    if not np.all(P.lam == P.lam[0]):
        raise ValueError("the SymPy derivation assumes one lambda for all agents")
    import sympy as sp

    start = time.perf_counter()
    # every signal is real: declaring it keeps SymPy's assumption queries cheap
    sym = symbolic.symbols(P.m, P.p, real=True)
    nr = sp.Symbol("nonroot", real=True)
    c, mu, rho, lam = ([sp.Float(float(v)) for v in a] for a in (P.c, P.mu, P.rho, P.lam[0]))
    eps = sp.Float(P.eps_scale) * sp.exp(-sp.Float(P.eps_rate) * sym.t)
    phis = agents.sympy_regressors(P.kind, sym.x)
    out = symbolic.backstepping(sym, phis, c, mu, rho, lam, eps, nr)
    thd = [e for row in out["theta_hat_dot"] for e in row]
    outs = [out["alpha"][-1], *out["zeta_dot"], *out["k_dot"], *thd]
    ths = [e for row in sym.th for e in row]
    args = [*sym.x, *sym.xi, *sym.zeta, *sym.k, *ths, sym.t, sym.s, sym.gamma, nr]
    reduced = sp.cse(outs)  # one elimination serves both printers
    fn_np = sp.lambdify(args, outs, modules="numpy", cse=lambda _: reduced)
    fn_jx = sp.lambdify(args, outs, modules="jax", cse=lambda _: reduced)
    ops = len(reduced[0])
    ctrl = SympyController(
        P.m, P.p, args, len(outs), fn_np, fn_jx, time.perf_counter() - start, ops
    )
    _SYMPY_CACHE[key] = ctrl
    return ctrl


def _split(P: Problem, Y):
    """The per-agent blocks of `Y` (shape (n, W, K)) as lists of (n, K) arrays."""
    m, r = P.m, P.known
    col = 0

    def take(q):
        nonlocal col
        col += q
        return [Y[:, col - q + j] for j in range(q)]

    x, xi, k = take(m), take(m), take(m - r)
    th = [take(q) for q in P.theta_dims]
    return x, xi, take(m), k, th


def _params(P: Problem, xp):
    col = (slice(None), None)
    return {
        "nonroot": xp.asarray(P.nonroot[col]),
        "gamma": xp.asarray(P.gamma[col]),
        "lam": [xp.asarray(P.lam[:, l][col]) for l in range(P.m)],
        "A": xp.asarray(P.A),
        "g": [xp.asarray(P.gains[:, l][col]) for l in range(P.m)],
        "theta": [xp.asarray(P.theta[:, j][col]) for j in range(P.p)],
        "amp": [xp.asarray(P.tau_amp[:, l][col]) for l in range(P.m)],
        "freq": [xp.asarray(P.tau_freq[:, l][col]) for l in range(P.m)],
        "phase": [xp.asarray(P.tau_phase[:, l][col]) for l in range(P.m)],
    }


def make_field(P: Problem, xp=np) -> Callable:
    """`field(t, y) -> (y', signals)` of the whole network in the module `xp`.

    `signals` is the controller's dict (see `benchmarks.references.m2`; for `m >= 3` only `u`),
    each entry of shape `(n, K)`.
    """
    prm = _params(P, xp)
    n, W, m = P.n, P.W, P.m
    if m == 2:
        lam1, lam2 = prm["lam"]
        K = m2.Constants(
            tuple(P.c), tuple(P.mu), tuple(P.rho), lam1, lam2, prm["gamma"], prm["nonroot"],
            P.eps_scale, P.eps_rate, P.known_gain,
        )  # fmt: skip
    else:
        fn = sympy_controller(P)
        fn = fn.fn_numpy if xp is np else fn.fn_jax

    def controller(t, x, xi, zeta, k, th, s):
        if m == 2:
            phis, dphi1 = agents.regressors(xp, P.kind, x)
            if P.known:
                return m2.known(xp, K, t, x, xi, zeta, k, th, s, phis)
            return m2.general(xp, K, t, x, xi, zeta, k, th, s, phis, dphi1)
        ths = [e for row in th for e in row]
        outs = fn(*x, *xi, *zeta, *k, *ths, t, s, prm["gamma"], prm["nonroot"])
        outs = [o + 0.0 * x[0] for o in outs]  # constants broadcast to (n, K)
        zd, kd, thd = outs[1 : 1 + m], outs[1 + m : 1 + 2 * m], outs[1 + 2 * m :]
        xid = [prm["nonroot"] * xi[q + 1] for q in range(m - 1)]
        top = prm["gamma"] * s - sum(prm["lam"][q] * xi[q] for q in range(m))
        xid.append(prm["nonroot"] * top)
        return {"u": outs[0], "xi_dot": xid, "zeta_dot": zd, "k_dot": kd, "theta_hat_dot": [thd]}

    def field(t, y):
        flat = y.ndim == 1
        Y = xp.reshape(y, (n, W, -1))
        x, xi, zeta, k, th = _split(P, Y)
        s = prm["A"] @ x[0]  # s_i = sum_j a_ij x_{j,1}
        sig = controller(t, x, xi, zeta, k, th, s)
        phis, _ = agents.regressors(xp, P.kind, x)
        xd = agents.plant(
            xp, t, x, sig["u"], phis, prm["g"], prm["theta"], prm["amp"], prm["freq"], prm["phase"]
        )
        thd = [e for row in sig["theta_hat_dot"] for e in row]
        out = xp.stack([*xd, *sig["xi_dot"], *sig["k_dot"], *thd, *sig["zeta_dot"]], axis=1)
        return (xp.reshape(out, (n * W,)) if flat else xp.reshape(out, (n * W, -1))), sig

    return field


def make_rhs(P: Problem, xp=np) -> Callable:
    """`f(t, y)` of the whole network in the module `xp` (`numpy` or `jax.numpy`)."""
    field = make_field(P, xp)
    return lambda t, y: field(t, y)[0]


def numpy_rhs(P: Problem) -> Callable:
    """`make_rhs` in NumPy."""
    return make_rhs(P, np)


def jax_rhs(P: Problem) -> Callable:
    """`make_rhs` in `jax.numpy`."""
    import jax.numpy as jnp

    return make_rhs(P, jnp)


def jac_sparsity(P: Problem) -> np.ndarray:
    """Structural sparsity of `df/dy`: dense per-agent blocks plus the neighbour outputs."""
    n, W = P.n, P.W
    S = np.zeros((n * W, n * W), dtype=bool)
    for i in range(n):
        S[i * W : (i + 1) * W, i * W : (i + 1) * W] = True
        for j in np.flatnonzero(P.A[i]):
            S[i * W : (i + 1) * W, j * W] = True
    return S
