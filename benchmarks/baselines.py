"""The closed loop written the way a user without mascot would write it.

Nothing here uses mascot's controller code: the agents are written out from the paper's
formulas, the controller of order ``m = 2`` by hand (every partial derivative of ``alpha_1``
spelt out), the controller of order ``m = 3`` derived with SymPy and lambdified with common
subexpression elimination. mascot is only read for the scenario's numbers (graph, design
constants, initial values), exactly what a user would type in from the scenario description.

Per-agent state order (``W`` entries per agent, agents stacked one after another):

    x_1..x_m, xi_1..xi_m, zeta_1..zeta_m, k_{r+1}..k_m, theta_hat_{r+1}, ..., theta_hat_m

with ``r`` the number of known-gain leading steps (Example 1: ``r = 1``) and ``theta_hat_l`` of
``l - 1 - r + p`` entries. :meth:`Problem.names` names every entry the way ``mascot`` does
(``x_1``, ``xi_2``, ``k_1``, ``zeta_2``, ``theta_hat_2[1]``), so states can be mapped.

Each right-hand side takes ``y`` of shape ``(n W,)`` or ``(n W, K)`` (``K`` states at once, for
SciPy's ``vectorized=True``). :func:`numpy_rhs` is NumPy; :func:`jax_rhs` is the same field in
``jax.numpy`` for diffrax.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable

import numpy as np

KINDS = ("norrbin_vessel", "example2", "third_order")


# ---------------------------------------------------------------------------------------------
# The problem: every number the right-hand side needs
# ---------------------------------------------------------------------------------------------


@dataclasses.dataclass
class Problem:
    name: str
    kind: str  # one of KINDS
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
        return [l - 1 - self.known + self.p for l in range(self.known + 1, self.m + 1)]

    @property
    def W(self) -> int:
        return 3 * self.m + (self.m - self.known) + sum(self.theta_dims)

    @property
    def size(self) -> int:
        return self.n * self.W

    def names(self) -> list[str]:
        m = self.m
        out = [f"x_{l}" for l in range(1, m + 1)]
        out += [f"xi_{l}" for l in range(1, m + 1)]
        out += [f"zeta_{l}" for l in range(1, m + 1)]
        out += [f"k_{l}" for l in range(self.known + 1, m + 1)]
        for l, q in zip(range(self.known + 1, m + 1), self.theta_dims, strict=True):
            out += [f"theta_hat_{l}[{j}]" for j in range(1, q + 1)]
        return out

    def y0(self) -> np.ndarray:
        """Initial state: plant and reference as given, every adaptive state zero."""
        Y = np.zeros((self.n, self.W))
        Y[:, : self.m] = self.x0
        Y[:, self.m : 2 * self.m] = self.xi0
        return Y.reshape(-1)

    def x1_index(self) -> np.ndarray:
        """Flat indices of the outputs ``x_{i,1}``."""
        return np.arange(self.n) * self.W


def _paper_agents(kind: str, n: int):
    """Gains, theta and disturbances (amplitude, frequency, phase) of agents 1..n, from the
    paper's formulas (ALGORITHM.md section 5) and the third-order agent's documentation."""
    g, th, amp, ph = [], [], [], []
    half = math.pi / 2
    for i in range(1, n + 1):
        sgn = (-1.0) ** i
        if kind == "norrbin_vessel":
            Wi, Mi, Ti = 0.4 - 0.05 * i, 20 + 0.5 * i, sgn + 0.02 * i
            g.append([1.0, Mi / Ti])
            th.append([-1.0 / Ti, -Wi / Ti])
            amp.append([0.0, 0.2 * i / Ti])
            ph.append([0.0, half])
        elif kind == "example2":
            g.append([1.1 - 0.1 * i, sgn * (0.5 + 0.1 * i)])
            th.append([1.0 - 0.1 * i])
            amp.append([0.6 - 0.1 * i, 0.1 * i])
            ph.append([0.0, half])
        elif kind == "third_order":
            g.append([1.1 - 0.1 * i, 1.0 + 0.05 * i, sgn * (0.5 + 0.1 * i)])
            th.append([1.0 - 0.1 * i])
            amp.append([0.2, 0.1, 0.05 * i])
            ph.append([0.0, half, 0.0])
        else:
            raise ValueError(f"unknown agent kind {kind!r}")
    amp = np.array(amp)
    return np.array(g), np.array(th), amp, np.ones_like(amp), np.array(ph)


SCENARIO_KINDS = {
    "example1_s1": "norrbin_vessel",
    "example1_s2": "norrbin_vessel",
    "example2": "example2",
    "third_order": "third_order",
}


def problem_from_scenario(sc, kind: str | None = None) -> Problem:
    """The numbers of a mascot scenario, in the form the plain right-hand sides use. ``kind``
    (one of :data:`KINDS`) names the agents; by default it follows from the scenario's name."""
    net = sc.network
    n, m = net.n, net.m
    kind = SCENARIO_KINDS[sc.name] if kind is None else kind
    g, th, amp, freq, ph = _paper_agents(kind, n)
    design = net.design
    per = {
        k: np.broadcast_to(np.asarray(getattr(design, k), float), (m,)).copy()
        for k in ("c", "mu", "rho")
    }
    x0 = np.asarray(sc.x0, float)
    xi0 = x0.copy() if sc.xi0 is None else np.asarray(sc.xi0, float).copy()
    gam = np.asarray(net.gammas(x0[:, 0]), float)
    root = net.topology.in_degree == 0
    xi0[root] = 0.0
    xi0[root, 0] = gam[root]
    known = len(design.known_gains)
    return Problem(
        name=sc.name,
        kind=kind,
        n=n,
        m=m,
        p=th.shape[1],
        known=known,
        known_gain=design.known_gains[0] if known else 1.0,
        A=np.asarray(net.topology.adjacency, float),
        gains=g,
        theta=th,
        tau_amp=amp,
        tau_freq=freq,
        tau_phase=ph,
        c=per["c"],
        mu=per["mu"],
        rho=per["rho"],
        lam=np.asarray(net.reference.lambdas(n), float),
        gamma=gam,
        nonroot=(~root).astype(float),
        eps_rate=float(design.epsilon.rate),
        eps_scale=float(design.epsilon.scale),
        t1=float(sc.t1),
        x0=x0,
        xi0=xi0,
    )


# ---------------------------------------------------------------------------------------------
# The agents' regressors, written out
# ---------------------------------------------------------------------------------------------


def _regressors(xp, kind: str, x):
    """``phi_1 .. phi_m`` as lists (one per step) of ``p`` arrays, and ``d phi_1 / d x_1``."""
    if kind == "norrbin_vessel":
        zero = 0.0 * x[1]
        return [[zero, zero], [x[1], x[1] ** 3]], [zero, zero]
    if kind == "example2":
        return [[xp.cos(x[0])], [x[0] * xp.sin(x[1])]], [-xp.sin(x[0])]
    if kind == "third_order":
        return [[xp.cos(x[0])], [x[0] * xp.sin(x[1])], [x[1] * xp.cos(x[2])]], [-xp.sin(x[0])]
    raise ValueError(kind)


def _nuss(xp, k):
    return k * k * xp.cos(k), 2.0 * k * xp.cos(k) - k * k * xp.sin(k)


# ---------------------------------------------------------------------------------------------
# m = 2 by hand
# ---------------------------------------------------------------------------------------------


def _controller_m2_general(xp, P: Problem, prm, t, x, xi, zeta, k, th, s):
    """Unknown gains at both steps (Example 2): ALGORITHM.md section 4 with every partial
    derivative of ``alpha_1`` written out. Returns u and the adaptive laws."""
    c1, c2 = P.c
    mu1, mu2 = P.mu
    rho1, rho2 = P.rho
    x1, x2 = x
    xi1, xi2 = xi
    z1_, z2_ = zeta
    k1, k2 = k
    th1, th2 = th  # p and 1 + p entries
    nr, gam, lam1, lam2 = prm["nonroot"], prm["gamma"], prm["lam1"], prm["lam2"]
    eps = P.eps_scale * xp.exp(-P.eps_rate * t)
    (phi1, phi2), dphi1 = _regressors(xp, P.kind, x)
    # reference generator (a root holds xi = [gamma, 0]); `where`, not a product with 0, so
    # that a finite-difference probe of a root's (unused) xi_2 cannot turn into 0 * inf
    xi1d = xp.where(nr > 0, xi2, 0.0)
    xi2d = xp.where(nr > 0, gam * s - lam1 * xi1 - lam2 * xi2, 0.0)
    # step 1
    z1 = x1 - xi1
    T1 = xp.tanh(z1 / eps)
    S1 = 1.0 - T1 * T1  # sech^2(z1/eps)
    th1phi1 = sum(a * b for a, b in zip(th1, phi1, strict=True))
    v1 = c1 * z1 + th1phi1 + z1_ * T1 - xi1d
    N1, dN1 = _nuss(xp, k1)
    k1d = v1 * z1
    th1d = [rho1 * f * z1 for f in phi1]
    z1d = mu1 * z1 * T1
    # partial derivatives of alpha_1 = N(k1) v1
    dv_dz = c1 + z1_ * S1 / eps  # d v1 / d z1 through c1 z1 + Delta1
    da_dx1 = N1 * (dv_dz + sum(a * b for a, b in zip(th1, dphi1, strict=True)))
    da_dxi1 = -N1 * dv_dz
    da_dxi2 = -N1 * nr
    da_dk1 = dN1 * v1
    da_dth1 = [N1 * f for f in phi1]
    da_dzeta1 = N1 * T1
    # eps' = -rate eps, so d/dt tanh(z1/eps) = S1 z1 rate / eps
    da_dt = N1 * z1_ * S1 * z1 * P.eps_rate / eps
    varpi1 = (
        da_dk1 * k1d
        + sum(a * b for a, b in zip(da_dth1, th1d, strict=True))
        + da_dzeta1 * z1d
        + da_dt
        + da_dxi1 * xi1d
        + da_dxi2 * xi2d
    )
    alpha1 = N1 * v1
    # step 2
    z2 = x2 - alpha1
    phibar2 = [da_dx1 * x2] + [f2 - da_dx1 * f1 for f1, f2 in zip(phi1, phi2, strict=True)]
    eta2 = xp.sqrt(1.0 + da_dx1 * da_dx1)
    T2 = xp.tanh(eta2 * z2 / eps)
    v2 = c2 * z2 + sum(a * b for a, b in zip(th2, phibar2, strict=True)) + z2_ * eta2 * T2 - varpi1
    N2, _ = _nuss(xp, k2)
    u = N2 * v2
    laws = {
        "xi": [xi1d, xi2d],
        "zeta": [z1d, mu2 * eta2 * z2 * T2],
        "k": [k1d, v2 * z2],
        "theta": th1d + [rho2 * f * z2 for f in phibar2],
    }
    return u, laws


def _controller_m2_known(xp, P: Problem, prm, t, x, xi, zeta, k, th, s):
    """Example 1: known first gain, no uncertainty at step 1 (ALGORITHM.md section 5)."""
    c1, c2 = P.c
    mu1, mu2 = P.mu
    rho2 = P.rho[1]
    g1 = P.known_gain
    x1, x2 = x
    xi1, xi2 = xi
    z1_, z2_ = zeta
    (k2,) = k
    (th2,) = th
    nr, gam, lam1, lam2 = prm["nonroot"], prm["gamma"], prm["lam1"], prm["lam2"]
    eps = P.eps_scale * xp.exp(-P.eps_rate * t)
    (_, phi2), _ = _regressors(xp, P.kind, x)
    xi1d = xp.where(nr > 0, xi2, 0.0)
    xi2d = xp.where(nr > 0, gam * s - lam1 * xi1 - lam2 * xi2, 0.0)
    z1 = x1 - xi1
    T1 = xp.tanh(z1 / eps)
    S1 = 1.0 - T1 * T1
    z1d = mu1 * z1 * T1
    # alpha = -(c1 z1 + Delta1 - xi1') / g1, Delta1 = zeta1 tanh(z1/eps)
    alpha = -(c1 * z1 + z1_ * T1 - xi1d) / g1
    dD_dz = z1_ * S1 / eps
    da_dx1 = -(c1 + dD_dz) / g1
    da_dxi1 = (c1 + dD_dz) / g1
    da_dxi2 = nr / g1
    da_dzeta1 = -T1 / g1
    da_dt = -(z1_ * S1 * z1 * P.eps_rate / eps) / g1
    # alpha' along the known dynamics x1' = g1 x2
    alpha_dot = da_dx1 * g1 * x2 + da_dxi1 * xi1d + da_dxi2 * xi2d + da_dzeta1 * z1d + da_dt
    z2 = x2 - alpha
    T2 = xp.tanh(z2 / eps)
    v2 = c2 * z2 + sum(a * b for a, b in zip(th2, phi2, strict=True)) + z2_ * T2 - alpha_dot
    N2, _ = _nuss(xp, k2)
    u = N2 * v2
    laws = {
        "xi": [xi1d, xi2d],
        "zeta": [z1d, mu2 * z2 * T2],
        "k": [v2 * z2],
        "theta": [rho2 * f * z2 for f in phi2],
    }
    return u, laws


# ---------------------------------------------------------------------------------------------
# any m (used for m = 3) with SymPy
# ---------------------------------------------------------------------------------------------


def _sympy_phis(kind: str, xs):
    import sympy as sp

    if kind == "example2":
        return [[sp.cos(xs[0])], [xs[0] * sp.sin(xs[1])]]
    if kind == "third_order":
        return [[sp.cos(xs[0])], [xs[0] * sp.sin(xs[1])], [xs[1] * sp.cos(xs[2])]]
    raise ValueError(f"no SymPy regressors for {kind!r}")


@dataclasses.dataclass
class SympyController:
    """A lambdified controller: ``fn(*args) -> [u, zeta'..., k'..., theta_hat'...]``."""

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
    """Derive the general design (every gain unknown) for ``P``'s regressors symbolically."""
    key = (
        P.kind,
        P.m,
        P.p,
        tuple(P.c),
        tuple(P.mu),
        tuple(P.rho),
        tuple(P.lam[0]),
        P.eps_rate,
        P.eps_scale,
    )
    if key in _SYMPY_CACHE:
        return _SYMPY_CACHE[key]
    if P.known:
        raise ValueError("the SymPy derivation covers the general design (no known gains)")
    if not np.all(P.lam == P.lam[0]):
        raise ValueError("the SymPy derivation assumes one lambda for all agents")
    import sympy as sp

    start = time.perf_counter()
    m, p = P.m, P.p
    # every signal is real: declaring it keeps SymPy's assumption queries cheap
    x = sp.symbols(f"x1:{m + 1}", real=True)
    xi = sp.symbols(f"xi1:{m + 1}", real=True)
    zeta = sp.symbols(f"zeta1:{m + 1}", real=True)
    k = sp.symbols(f"k1:{m + 1}", real=True)
    th = [sp.symbols(f"th{l}_1:{l - 1 + p + 1}", real=True) for l in range(1, m + 1)]
    t, s, gam, nr = sp.symbols("t s gamma nonroot", real=True)
    c, mu, rho = (tuple(sp.Float(float(v)) for v in arr) for arr in (P.c, P.mu, P.rho))
    lam = [sp.Float(float(v)) for v in P.lam[0]]
    eps = sp.Float(P.eps_scale) * sp.exp(-sp.Float(P.eps_rate) * t)
    phis = _sympy_phis(P.kind, x)

    def N(kk):
        return kk**2 * sp.cos(kk)

    xid = [nr * xi[q + 1] for q in range(m - 1)]
    xid.append(nr * (gam * s - sum(lam[q] * xi[q] for q in range(m))))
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
        robust = sp.tanh(eta * z / eps)
        v = c[l - 1] * z + sum(a_ * b_ for a_, b_ in zip(th[l - 1], phibar, strict=True))
        v += zeta[l - 1] * eta * robust - varpi
        kd.append(v * z)
        zd.append(mu[l - 1] * eta * z * robust)
        thd.append([rho[l - 1] * f * z for f in phibar])
        alpha = N(k[l - 1]) * v
    outs = [alpha, *zd, *kd, *[e for row in thd for e in row]]
    args = [*x, *xi, *zeta, *k, *[e for row in th for e in row], t, s, gam, nr]
    reduced = sp.cse(outs)  # one elimination serves both printers
    fn_np = sp.lambdify(args, outs, modules="numpy", cse=lambda _: reduced)
    fn_jx = sp.lambdify(args, outs, modules="jax", cse=lambda _: reduced)
    ops = len(reduced[0])
    ctrl = SympyController(m, p, args, len(outs), fn_np, fn_jx, time.perf_counter() - start, ops)
    _SYMPY_CACHE[key] = ctrl
    return ctrl


# ---------------------------------------------------------------------------------------------
# The network
# ---------------------------------------------------------------------------------------------


def _split(P: Problem, Y):
    """Views of the per-agent blocks of ``Y`` (shape (n, W, K)) as lists of (n, K) arrays."""
    m, r = P.m, P.known
    col = 0

    def take(q):
        nonlocal col
        out = [Y[:, col + j] for j in range(q)]
        col += q
        return out

    x, xi, zeta, k = take(m), take(m), take(m), take(m - r)
    th = [take(q) for q in P.theta_dims]
    return x, xi, zeta, k, th


def _params(P: Problem, xp):
    col = (slice(None), None)
    return {
        "nonroot": xp.asarray(P.nonroot[col]),
        "gamma": xp.asarray(P.gamma[col]),
        "lam1": xp.asarray(P.lam[:, 0][col]),
        "lam2": xp.asarray(P.lam[:, 1][col]) if P.m > 1 else None,
        "A": xp.asarray(P.A),
        "g": [xp.asarray(P.gains[:, l][col]) for l in range(P.m)],
        "theta": [xp.asarray(P.theta[:, j][col]) for j in range(P.p)],
        "amp": [xp.asarray(P.tau_amp[:, l][col]) for l in range(P.m)],
        "freq": [xp.asarray(P.tau_freq[:, l][col]) for l in range(P.m)],
        "phase": [xp.asarray(P.tau_phase[:, l][col]) for l in range(P.m)],
    }


def make_rhs(P: Problem, xp=np) -> Callable:
    """``f(t, y)`` of the whole network in the module ``xp`` (``numpy`` or ``jax.numpy``)."""
    prm = _params(P, xp)
    n, W, m = P.n, P.W, P.m
    if m == 2:
        ctrl2 = _controller_m2_known if P.known else _controller_m2_general
        sym = None
    else:
        sym = sympy_controller(P)
        fn = sym.fn_numpy if xp is np else sym.fn_jax

    def controller(t, x, xi, zeta, k, th, s):
        if sym is None:
            return ctrl2(xp, P, prm, t, x, xi, zeta, k, th, s)
        outs = fn(
            *x, *xi, *zeta, *k, *[e for row in th for e in row], t, s, prm["gamma"], prm["nonroot"]
        )
        outs = [o + 0.0 * x[0] for o in outs]  # constants broadcast to (n, K)
        u = outs[0]
        zd = outs[1 : 1 + m]
        kd = outs[1 + m : 1 + 2 * m]
        thd = outs[1 + 2 * m :]
        xid = [prm["nonroot"] * xi[q + 1] for q in range(m - 1)]
        top = prm["gamma"] * s - sum(xp.asarray(P.lam[:, q][:, None]) * xi[q] for q in range(m))
        xid.append(prm["nonroot"] * top)
        return u, {"xi": xid, "zeta": zd, "k": kd, "theta": thd}

    def rhs(t, y):
        flat = y.ndim == 1
        Y = xp.reshape(y, (n, W, -1))
        x, xi, zeta, k, th = _split(P, Y)
        s = prm["A"] @ x[0]  # s_i = sum_j a_ij x_{j,1}
        u, laws = controller(t, x, xi, zeta, k, th, s)
        phis, _ = _regressors(xp, P.kind, x)
        xd = []
        for l in range(m):
            drive = x[l + 1] if l + 1 < m else u
            thphi = sum(prm["theta"][j] * phis[l][j] for j in range(P.p))
            tau = prm["amp"][l] * xp.sin(prm["freq"][l] * t + prm["phase"][l])
            xd.append(prm["g"][l] * drive + thphi + tau)
        parts = [*xd, *laws["xi"], *laws["zeta"], *laws["k"], *laws["theta"]]
        out = xp.stack(parts, axis=1)  # (n, W, K)
        return xp.reshape(out, (n * W,)) if flat else xp.reshape(out, (n * W, -1))

    return rhs


def numpy_rhs(P: Problem) -> Callable:
    return make_rhs(P, np)


def jax_rhs(P: Problem) -> Callable:
    import jax.numpy as jnp

    return make_rhs(P, jnp)


def jac_sparsity(P: Problem) -> np.ndarray:
    """Structural sparsity of ``df/dy``: dense per-agent blocks plus the neighbour outputs."""
    n, W = P.n, P.W
    S = np.zeros((n * W, n * W), dtype=bool)
    for i in range(n):
        S[i * W : (i + 1) * W, i * W : (i + 1) * W] = True
        for j in np.flatnonzero(P.A[i]):
            S[i * W : (i + 1) * W, j * W] = True
    return S
