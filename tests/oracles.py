"""Independent reference implementations ("oracles") for the mascot controller.

Everything here is derived directly from the paper's equations (2)-(9) and from the
restatement of the algorithm in the project documentation; nothing is imported from the
``mascot`` package, so the library can be checked against these functions.

Contents
--------
(a) :func:`closed_form_m2` - the general design (unknown gains at every step) for ``m = 2``,
    with every partial derivative of ``alpha_1`` written out by hand (``math`` / NumPy only).
(b) :func:`sympy_controller` - a SymPy derivation of the general design for any ``m``,
    lambdified (with common-subexpression elimination) and cached.
(c) :func:`known_gain_m2` - the specialised design of the paper's Example 1 (known first gain),
    in closed form.
(d) :func:`plant_rhs_example1`, :func:`plant_rhs_example2` - the two example plants.
(e) :func:`reference_network_rhs`, :func:`reference_initial_state`, :func:`reference_solution` -
    the full closed loop of the three paper cases, for integration with SciPy.

Conventions shared by all functions
-----------------------------------
* Nussbaum function ``N(k) = k**2 cos k``, ``N'(k) = 2 k cos k - k**2 sin k``.
* ``epsilon(t) = exp(-0.05 t)``, ``epsilon'(t) = -0.05 epsilon(t)``.
* ``s`` is the neighbour output sum ``s_i = sum_j a_ij x_{j,1}``; it enters only through the
  reference generator's last equation ``xi_m' = gamma s - sum_p lam_p xi_p``.
* For the root agent (``is_root=True``) every ``xi'`` is zero (its ``xi`` is held at
  ``[gamma, 0, ..., 0]`` by the caller).
* Step 1 of the general design uses the *state* ``xi_2`` (which equals ``xi_1'`` for a non-root
  agent) when ``m >= 2``; for ``m = 1`` it uses ``xi_1'`` from the generator law.
* The closed forms evaluate one agent at one instant. Their arithmetic is plain Python floats
  (the closed loop is small, and this keeps the right-hand side cheap for stiff solvers).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable, Sequence

import numpy as np

EPS_RATE = 0.05
"""Decay rate of the robustness width ``epsilon(t) = exp(-EPS_RATE t)``."""

N_AGENTS = 5

CASES = ("example1_s1", "example1_s2", "example2")
"""Names of the three closed-loop cases understood by :func:`reference_network_rhs`."""


# ---------------------------------------------------------------------------------------------
# Small utilities
# ---------------------------------------------------------------------------------------------


def nussbaum(k: float) -> float:
    """``N(k) = k^2 cos k``."""
    return k * k * math.cos(k)


def nussbaum_prime(k: float) -> float:
    """``N'(k) = 2 k cos k - k^2 sin k``."""
    return 2.0 * k * math.cos(k) - k * k * math.sin(k)


def epsilon(t: float) -> float:
    """``epsilon(t) = exp(-0.05 t)``."""
    return math.exp(-EPS_RATE * t)


def _sech2(w: float) -> float:
    """``sech(w)^2 = 1 - tanh(w)^2``, evaluated without overflow or cancellation."""
    e = math.exp(-2.0 * abs(w))
    return 4.0 * e / ((1.0 + e) * (1.0 + e))


def _vec(a) -> np.ndarray:
    return np.atleast_1d(np.asarray(a, dtype=float))


def _floats(a) -> list[float]:
    return [float(v) for v in np.atleast_1d(np.asarray(a, dtype=float))]


def _dot(a: Sequence[float], b: Sequence[float]) -> float:
    total = 0.0
    for ai, bi in zip(a, b, strict=True):
        total += ai * bi
    return total


def _xi_law(xi1, xi2, s, lam1, lam2, gamma, is_root) -> tuple[float, float]:
    """``(xi1', xi2')`` of the second-order reference generator (zero for the root)."""
    if is_root:
        return 0.0, 0.0
    return xi2, gamma * s - lam1 * xi1 - lam2 * xi2


# ---------------------------------------------------------------------------------------------
# (a) Closed-form general design for m = 2
# ---------------------------------------------------------------------------------------------


def _general_m2_core(
    x1, x2, xi1, xi2, k1, k2, th1, th2, zeta1, zeta2, t, s,
    c1, c2, mu1, mu2, rho1, rho2, lam1, lam2, gamma, is_root, p1, dp1, p2,
) -> dict:  # fmt: skip
    """Scalar core of :func:`closed_form_m2` (vectors are Python lists of floats)."""
    eps = math.exp(-EPS_RATE * t)
    deps = -EPS_RATE * eps

    # Reference-output generator, eq. (2).
    xi1_dot, xi2_dot = _xi_law(xi1, xi2, s, lam1, lam2, gamma, is_root)

    # Step 1, eqs. (3)-(4).
    z1 = x1 - xi1
    w1 = z1 / eps
    tanh1 = math.tanh(w1)
    sech2_1 = _sech2(w1)
    delta1 = zeta1 * tanh1
    v1 = c1 * z1 + _dot(th1, p1) + delta1 - xi2
    n1 = k1 * k1 * math.cos(k1)
    dn1 = 2.0 * k1 * math.cos(k1) - k1 * k1 * math.sin(k1)
    alpha1 = n1 * v1
    k1_dot = v1 * z1
    th1_dot = [rho1 * pj * z1 for pj in p1]
    zeta1_dot = mu1 * z1 * tanh1

    # Partial derivatives of alpha_1 = N(k1) * v1(x1, xi1, xi2, theta_hat_1, zeta1, t):
    #   d Delta1 / d z1 = zeta1 sech^2(z1/eps) / eps
    #   d Delta1 / d t  = zeta1 sech^2(z1/eps) * d(z1/eps)/dt = zeta1 sech^2 * (-z1 eps' / eps^2)
    #   d v1 / d x1 = c1 + theta_hat_1 . phi1'(x1) + d Delta1 / d z1
    #   d v1 / d xi1 = -c1 - d Delta1 / d z1
    #   d v1 / d xi2 = -1,  d alpha1 / d k1 = N'(k1) v1
    ddelta1_dz1 = zeta1 * sech2_1 / eps
    da_x1 = n1 * (c1 + _dot(th1, dp1) + ddelta1_dz1)
    da_xi1 = -n1 * (c1 + ddelta1_dz1)
    da_xi2 = -n1
    da_k1 = dn1 * v1
    da_th1 = [n1 * pj for pj in p1]
    da_zeta1 = n1 * tanh1
    da_t = n1 * zeta1 * sech2_1 * (-z1 * deps / (eps * eps))

    varpi1 = (
        da_k1 * k1_dot
        + _dot(da_th1, th1_dot)
        + da_zeta1 * zeta1_dot
        + da_t
        + da_xi1 * xi1_dot
        + da_xi2 * xi2_dot
    )

    # Step 2, eqs. (5)-(9).
    phibar2 = [da_x1 * x2] + [p2j - da_x1 * p1j for p2j, p1j in zip(p2, p1, strict=True)]
    eta2 = math.sqrt(1.0 + da_x1 * da_x1)
    z2 = x2 - alpha1
    tanh2 = math.tanh(eta2 * z2 / eps)
    delta2 = zeta2 * eta2 * tanh2
    v2 = c2 * z2 + _dot(th2, phibar2) + delta2 - varpi1
    u = k2 * k2 * math.cos(k2) * v2
    return {
        "z": (z1, z2),
        "alpha1": alpha1,
        "u": u,
        "v": (v1, v2),
        "phibar2": phibar2,
        "eta2": eta2,
        "varpi1": varpi1,
        "k_dot": (k1_dot, v2 * z2),
        "theta_hat_dot": (th1_dot, [rho2 * z2 * pj for pj in phibar2]),
        "zeta_dot": (zeta1_dot, mu2 * eta2 * z2 * tanh2),
        "xi_dot": (xi1_dot, xi2_dot),
        "dalpha1": {
            "x1": da_x1,
            "xi1": da_xi1,
            "xi2": da_xi2,
            "k1": da_k1,
            "theta_hat1": da_th1,
            "zeta1": da_zeta1,
            "t": da_t,
        },
    }


def closed_form_m2(
    x,
    xi,
    k,
    theta_hat,
    zeta,
    t: float,
    s: float,
    c,
    mu,
    rho,
    lam,
    gamma: float,
    is_root: bool,
    phi1: Callable[[float], Sequence[float]],
    dphi1: Callable[[float], Sequence[float]],
    phi2: Callable[[float, float], Sequence[float]],
) -> dict:
    """General design of the paper (eqs. (3)-(9)) for one agent of order ``m = 2``.

    Parameters
    ----------
    x, xi, k, zeta : arrays of shape (2,)
        Plant state, reference-generator state, Nussbaum arguments, robust-term estimates.
    theta_hat : pair ``(th1, th2)``
        ``th1`` of shape (p,), ``th2`` of shape (1+p,).
    t, s : floats
        Time and neighbour output sum ``s = sum_j a_ij x_{j,1}``.
    c, mu, rho, lam : arrays of shape (2,)
        Design constants per step; ``lam = (lambda_1, lambda_2)``.
    gamma : float
        ``lambda_1 / d_i`` (unused for the root, whose ``xi'`` is zero).
    is_root : bool
        Root agent: ``xi' = 0``.
    phi1, dphi1, phi2 : callables
        ``phi1(x1) -> (p,)``, its derivative ``dphi1(x1) -> (p,)``, ``phi2(x1, x2) -> (p,)``.

    Returns
    -------
    dict with keys
        ``z`` (2,), ``alpha1``, ``u``, ``v`` (2,) (``alpha_l = N(k_l) v_l``), ``phibar2`` (1+p,),
        ``eta2``, ``varpi1``, ``k_dot`` (2,), ``theta_hat_dot`` (pair (p,), (1+p,)),
        ``zeta_dot`` (2,), ``xi_dot`` (2,), and ``dalpha1`` (dict of the hand-derived partials
        of ``alpha_1``: keys ``x1, xi1, xi2, k1, theta_hat1 (p,), zeta1, t``).
    """
    x1, x2 = _floats(x)
    xi1, xi2 = _floats(xi)
    k1, k2 = _floats(k)
    zeta1, zeta2 = _floats(zeta)
    c1, c2 = _floats(c)
    mu1, mu2 = _floats(mu)
    rho1, rho2 = _floats(rho)
    lam1, lam2 = _floats(lam)
    th1, th2 = _floats(theta_hat[0]), _floats(theta_hat[1])
    p1, dp1, p2 = _floats(phi1(x1)), _floats(dphi1(x1)), _floats(phi2(x1, x2))
    if not (len(th1) == len(p1) == len(dp1) == len(p2) and len(th2) == len(p1) + 1):
        raise ValueError("theta_hat and regressor lengths do not match (p, 1+p)")
    core = _general_m2_core(
        x1, x2, xi1, xi2, k1, k2, th1, th2, zeta1, zeta2, float(t), float(s),
        c1, c2, mu1, mu2, rho1, rho2, lam1, lam2, float(gamma), bool(is_root), p1, dp1, p2,
    )  # fmt: skip
    out = {
        key: (np.array(val) if isinstance(val, (tuple, list)) else val)
        for key, val in core.items()
        if key not in ("theta_hat_dot", "dalpha1")
    }
    out["theta_hat_dot"] = tuple(np.array(v) for v in core["theta_hat_dot"])
    out["dalpha1"] = dict(core["dalpha1"], theta_hat1=np.array(core["dalpha1"]["theta_hat1"]))
    return out


# ---------------------------------------------------------------------------------------------
# (c) Closed-form known-first-gain design of Example 1
# ---------------------------------------------------------------------------------------------


def _known_gain_core(
    x1, x2, xi1, xi2, k, th, zeta1, zeta2, t, s, c1, c2, mu1, mu2, rho, lam1, lam2, gamma,
    is_root, p2,
) -> dict:  # fmt: skip
    """Scalar core of :func:`known_gain_m2`."""
    eps = math.exp(-EPS_RATE * t)
    deps = -EPS_RATE * eps
    xi1_dot, xi2_dot = _xi_law(xi1, xi2, s, lam1, lam2, gamma, is_root)

    z1 = x1 - xi1
    w1 = z1 / eps
    tanh1 = math.tanh(w1)
    sech2_1 = _sech2(w1)
    alpha = -c1 * z1 - zeta1 * tanh1 + xi2
    zeta1_dot = mu1 * z1 * tanh1

    # Partials of alpha(x1, xi1, xi2, zeta1, t) = -c1 (x1 - xi1) - zeta1 tanh((x1 - xi1)/eps) + xi2.
    ddelta1_dz1 = zeta1 * sech2_1 / eps
    da_x1 = -c1 - ddelta1_dz1
    da_xi1 = c1 + ddelta1_dz1
    da_xi2 = 1.0
    da_zeta1 = -tanh1
    da_t = -zeta1 * sech2_1 * (-z1 * deps / (eps * eps))
    alpha_dot = da_x1 * x2 + da_xi1 * xi1_dot + da_xi2 * xi2_dot + da_zeta1 * zeta1_dot + da_t

    z2 = x2 - alpha
    tanh2 = math.tanh(z2 / eps)
    v = c2 * z2 + _dot(th, p2) + zeta2 * tanh2 - alpha_dot
    return {
        "z": (z1, z2),
        "alpha1": alpha,
        "alpha1_dot": alpha_dot,
        "v": v,
        "u": k * k * math.cos(k) * v,
        "k_dot": v * z2,
        "theta_hat_dot": [rho * pj * z2 for pj in p2],
        "zeta_dot": (zeta1_dot, mu2 * z2 * tanh2),
        "xi_dot": (xi1_dot, xi2_dot),
    }


def known_gain_m2(
    x,
    xi,
    k: float,
    theta_hat,
    zeta,
    t: float,
    s: float,
    c,
    mu,
    rho: float,
    lam,
    gamma: float,
    is_root: bool,
    phi2: Callable[[float, float], Sequence[float]],
) -> dict:
    """Example 1's specialised design (first gain known, ``g_1 = 1``, ``phi_1 = 0``).

    ``alpha = -c1 z1 - Delta1 + xi2`` with ``Delta1 = zeta1 tanh(z1/eps)``;
    ``u = N(k) (c2 z2 + theta_hat^T phi2 + Delta2 - alpha')`` with ``Delta2 = zeta2 tanh(z2/eps)``
    and the exact ``alpha' = da/dx1 x2 + da/dxi1 xi1' + da/dxi2 xi2' + da/dzeta1 zeta1' + da/dt``
    (``xi1' = xi2`` for a non-root agent, so this is the documented formula; all ``xi'`` vanish
    for the root).

    Parameters
    ----------
    x, xi, zeta : arrays of shape (2,)
    k : float
        The single Nussbaum argument.
    theta_hat : array of shape (p,)
    c, mu, lam : arrays of shape (2,)
    rho : float
        Adaptation gain of ``theta_hat``.
    phi2 : callable ``phi2(x1, x2) -> (p,)``

    Returns
    -------
    dict with keys ``z`` (2,), ``alpha1``, ``alpha1_dot``, ``v`` (the bracket of ``u``), ``u``,
    ``k_dot`` (float), ``theta_hat_dot`` (p,), ``zeta_dot`` (2,), ``xi_dot`` (2,).
    """
    x1, x2 = _floats(x)
    xi1, xi2 = _floats(xi)
    zeta1, zeta2 = _floats(zeta)
    c1, c2 = _floats(c)
    mu1, mu2 = _floats(mu)
    lam1, lam2 = _floats(lam)
    th = _floats(theta_hat)
    p2 = _floats(phi2(x1, x2))
    if len(th) != len(p2):
        raise ValueError("theta_hat and phi2 lengths differ")
    core = _known_gain_core(
        x1, x2, xi1, xi2, float(k), th, zeta1, zeta2, float(t), float(s), c1, c2, mu1, mu2,
        float(rho), lam1, lam2, float(gamma), bool(is_root), p2,
    )  # fmt: skip
    return {
        key: (np.array(val) if isinstance(val, (tuple, list)) else val) for key, val in core.items()
    }


# ---------------------------------------------------------------------------------------------
# (b) SymPy derivation for general m
# ---------------------------------------------------------------------------------------------


def x_symbols(m: int):
    """The SymPy symbols ``x1..xm`` in which ``phi_exprs`` must be written."""
    import sympy as sp

    return tuple(sp.Symbol(f"x{j}") for j in range(1, m + 1))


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


class SympyController:
    """Numeric evaluator of a SymPy-derived controller (see :func:`sympy_controller`).

    Call it as ``ctrl(x, xi, k, theta_hat, zeta, t, s, c, mu, rho, lam, gamma)`` with
    ``x, xi, k, zeta, c, mu, rho, lam`` of shape (m,) and ``theta_hat`` a sequence of m arrays
    (``theta_hat[l-1]`` of length ``l-1+p``). Returns a dict with keys ``z`` (m,),
    ``alpha`` (m,) (``alpha[m-1] = u``), ``u``, ``v`` (m,), ``phibar`` (list of m arrays,
    ``phibar[0] = phi_1``), ``eta`` (m,) (``eta[0] = 1``), ``varpi`` (m-1,), ``k_dot`` (m,),
    ``theta_hat_dot`` (list of m arrays), ``zeta_dot`` (m,), ``xi_dot`` (m,), and ``dalpha_dx``
    (list of m-1 arrays, ``dalpha_dx[l-1] = d alpha_l / d x_{1..l}``).
    """

    def __init__(self, m: int, p: int, is_root: bool, func, derive_seconds: float):
        self.m = m
        self.p = p
        self.is_root = is_root
        self._func = func
        self.derive_seconds = derive_seconds  # symbolic derivation + lambdify, in seconds
        self.symbolic_seconds = derive_seconds  # symbolic derivation alone (set by the builder)

    def __call__(self, x, xi, k, theta_hat, zeta, t, s, c, mu, rho, lam, gamma) -> dict:
        m, p = self.m, self.p
        th_flat = []
        for ell in range(m):
            th = _vec(theta_hat[ell])
            if th.shape != (ell + p,):
                raise ValueError(f"theta_hat[{ell}] must have length {ell + p}")
            th_flat.extend(th.tolist())
        args = (
            list(_vec(x))
            + list(_vec(xi))
            + list(_vec(k))
            + th_flat
            + list(_vec(zeta))
            + [float(t), float(s)]
            + list(_vec(c))
            + list(_vec(mu))
            + list(_vec(rho))
            + list(_vec(lam))
            + [float(gamma)]
        )
        flat = np.array([float(np.real(o)) for o in self._func(*args)], dtype=float)
        pos = 0

        def take(n):
            nonlocal pos
            out = flat[pos : pos + n].copy()
            pos += n
            return out

        z = take(m)
        alpha = take(m)
        v = take(m)
        phibar = [take(ell + p) for ell in range(m)]
        eta = take(m)
        varpi = take(m - 1)
        k_dot = take(m)
        theta_hat_dot = [take(ell + p) for ell in range(m)]
        zeta_dot = take(m)
        xi_dot = take(m)
        dalpha_dx = [take(ell) for ell in range(1, m)]
        return {
            "z": z,
            "alpha": alpha,
            "u": float(alpha[-1]),
            "v": v,
            "phibar": phibar,
            "eta": eta,
            "varpi": varpi,
            "k_dot": k_dot,
            "theta_hat_dot": theta_hat_dot,
            "zeta_dot": zeta_dot,
            "xi_dot": xi_dot,
            "dalpha_dx": dalpha_dx,
        }


def sympy_controller(m: int, p: int, phi_exprs: Sequence, is_root: bool = False) -> SympyController:
    """Derive the general design (eqs. (3)-(9)) for order ``m`` with SymPy.

    ``phi_exprs`` is a list of ``m`` entries; entry ``l-1`` is ``phi_l`` written in the symbols
    ``x1..xl`` of :func:`x_symbols` (a single expression if ``p = 1``, else a list of ``p``).
    The derivation is exact symbolic differentiation of the nested virtual controls: the
    adaptive laws ``k_p'``, ``theta_hat_p'``, ``zeta_p'`` and the generator law ``xi_p'`` enter
    ``varpi_{l-1}`` as expressions in the state, so the derivatives of ``alpha_l`` contain
    second derivatives of ``alpha_{l-1}`` and so on. ``epsilon(t) = exp(-t/20)`` is explicit in
    ``t``, so ``d alpha / d t`` collects every explicit time dependence. Design constants stay
    symbolic, so one derivation serves every choice of constants. Results are cached per
    ``(m, p, phi_exprs, is_root)``.
    """
    return _derive(int(m), int(p), _phi_key(int(m), int(p), phi_exprs), bool(is_root))


@functools.cache
def _derive(m: int, p: int, phi_key: tuple, is_root: bool) -> SympyController:
    import time

    import sympy as sp

    start = time.perf_counter()
    xs = x_symbols(m)
    xis = tuple(sp.Symbol(f"xi{j}") for j in range(1, m + 1))
    ks = tuple(sp.Symbol(f"k{j}") for j in range(1, m + 1))
    ths = tuple(
        tuple(sp.Symbol(f"th{ell}_{j}") for j in range(1, ell - 1 + p + 1))
        for ell in range(1, m + 1)
    )
    zetas = tuple(sp.Symbol(f"zeta{j}") for j in range(1, m + 1))
    t, s = sp.symbols("t s")
    cs = tuple(sp.Symbol(f"c{j}") for j in range(1, m + 1))
    mus = tuple(sp.Symbol(f"mu{j}") for j in range(1, m + 1))
    rhos = tuple(sp.Symbol(f"rho{j}") for j in range(1, m + 1))
    lams = tuple(sp.Symbol(f"lam{j}") for j in range(1, m + 1))
    gamma = sp.Symbol("gamma")

    eps = sp.exp(-sp.Rational(1, 20) * t)

    def nuss(kk):
        return kk**2 * sp.cos(kk)

    phi = [list(row) for row in phi_key]

    if is_root:
        xi_dot = [sp.Integer(0)] * m
    else:
        xi_dot = list(xis[1:]) + [gamma * s - sum(lams[j] * xis[j] for j in range(m))]

    z_list, alpha_list, v_list, phibar_list, eta_list, varpi_list = [], [], [], [], [], []
    k_dot, th_dot, zeta_dot, dalpha_dx = [], [], [], []

    # Step 1.
    z1 = xs[0] - xis[0]
    xi1_prime = xis[1] if m >= 2 else xi_dot[0]
    tanh1 = sp.tanh(z1 / eps)
    v1 = cs[0] * z1 + sum(ths[0][j] * phi[0][j] for j in range(p)) + zetas[0] * tanh1 - xi1_prime
    z_list.append(z1)
    v_list.append(v1)
    alpha_list.append(nuss(ks[0]) * v1)
    phibar_list.append(list(phi[0]))
    eta_list.append(sp.Integer(1))
    k_dot.append(v1 * z1)
    th_dot.append([rhos[0] * phi[0][j] * z1 for j in range(p)])
    zeta_dot.append(mus[0] * z1 * tanh1)

    # Steps 2..m.
    for ell in range(2, m + 1):
        a = alpha_list[ell - 2]
        da_dx = [sp.diff(a, xs[q]) for q in range(ell - 1)]
        dalpha_dx.append(da_dx)
        phibar = [da_dx[q] * xs[q + 1] for q in range(ell - 1)] + [
            phi[ell - 1][j] - sum(da_dx[q] * phi[q][j] for q in range(ell - 1)) for j in range(p)
        ]
        varpi = sp.diff(a, t)
        for q in range(ell - 1):
            varpi += sp.diff(a, ks[q]) * k_dot[q]
            varpi += sum(sp.diff(a, ths[q][j]) * th_dot[q][j] for j in range(len(ths[q])))
            varpi += sp.diff(a, zetas[q]) * zeta_dot[q]
        for q in range(ell):
            varpi += sp.diff(a, xis[q]) * xi_dot[q]
        eta = sp.sqrt(1 + sum(d**2 for d in da_dx))
        z = xs[ell - 1] - a
        tanh_l = sp.tanh(eta * z / eps)
        v = (
            cs[ell - 1] * z
            + sum(ths[ell - 1][j] * phibar[j] for j in range(ell - 1 + p))
            + zetas[ell - 1] * eta * tanh_l
            - varpi
        )
        z_list.append(z)
        v_list.append(v)
        alpha_list.append(nuss(ks[ell - 1]) * v)
        phibar_list.append(phibar)
        eta_list.append(eta)
        varpi_list.append(varpi)
        k_dot.append(v * z)
        th_dot.append([rhos[ell - 1] * phibar[j] * z for j in range(ell - 1 + p)])
        zeta_dot.append(mus[ell - 1] * eta * z * tanh_l)

    outputs = (
        z_list
        + alpha_list
        + v_list
        + [e for row in phibar_list for e in row]
        + eta_list
        + varpi_list
        + k_dot
        + [e for row in th_dot for e in row]
        + zeta_dot
        + list(xi_dot)
        + [e for row in dalpha_dx for e in row]
    )
    args = (
        list(xs)
        + list(xis)
        + list(ks)
        + [e for row in ths for e in row]
        + list(zetas)
        + [t, s]
        + list(cs)
        + list(mus)
        + list(rhos)
        + list(lams)
        + [gamma]
    )
    symbolic_seconds = time.perf_counter() - start
    func = sp.lambdify(args, outputs, modules="numpy", cse=True)
    ctrl = SympyController(m, p, is_root, func, time.perf_counter() - start)
    ctrl.symbolic_seconds = symbolic_seconds
    return ctrl


# ---------------------------------------------------------------------------------------------
# (d) The paper's example plants (agent index i is 1-based)
# ---------------------------------------------------------------------------------------------


def example1_params(i: int) -> dict:
    """Norrbin vessel ``i`` (1-based): ``W, M, T`` and derived ``g2 = M/T``, ``theta``."""
    W = 0.4 - 0.05 * i
    M = 20.0 + 0.5 * i
    T = (-1.0) ** i + 0.02 * i
    return {"W": W, "M": M, "T": T, "g2": M / T, "theta": np.array([-1.0 / T, -W / T])}


def example1_phi2(x1: float, x2: float) -> np.ndarray:
    """Example 1 regressor ``phi_{i,2} = [x2, x2^3]``."""
    return np.array([x2, x2**3])


def _plant1_core(i: int, x1: float, x2: float, u: float, t: float) -> tuple[float, float]:
    # Strict-feedback form: x2' = g2 u + theta^T [x2, x2^3] + rho_i(t) / T.
    W = 0.4 - 0.05 * i
    M = 20.0 + 0.5 * i
    T = (-1.0) ** i + 0.02 * i
    dx2 = (M / T) * u + (-1.0 / T) * x2 + (-W / T) * x2**3 + 0.2 * i * math.cos(t) / T
    return x2, dx2


def plant_rhs_example1(i: int, x, u: float, t: float) -> np.ndarray:
    """Vessel ``i``: ``T th'' + th' + W th'^3 = M psi + 0.2 i cos t`` as ``x' = f(x, u, t)``.

    Written as the paper's strict-feedback form ``x1' = x2``,
    ``x2' = g2 u + theta^T [x2, x2^3] + rho_i(t)/T`` with ``g2 = M/T``, ``theta = [-1/T, -W/T]``.
    """
    x1, x2 = _floats(x)
    return np.array(_plant1_core(int(i), x1, x2, float(u), float(t)))


def example2_params(i: int) -> dict:
    """Example 2 agent ``i`` (1-based): gains ``g1, g2`` and the scalar parameter ``theta``."""
    return {"g1": 1.1 - 0.1 * i, "g2": (-1.0) ** i * (0.5 + 0.1 * i), "theta": 1.0 - 0.1 * i}


def example2_phi1(x1: float) -> np.ndarray:
    """Example 2 regressor ``phi_{i,1} = [cos x1]``."""
    return np.array([math.cos(x1)])


def example2_dphi1(x1: float) -> np.ndarray:
    """Derivative of :func:`example2_phi1`: ``[-sin x1]``."""
    return np.array([-math.sin(x1)])


def example2_phi2(x1: float, x2: float) -> np.ndarray:
    """Example 2 regressor ``phi_{i,2} = [x1 sin x2]``."""
    return np.array([x1 * math.sin(x2)])


def _plant2_core(i: int, x1: float, x2: float, u: float, t: float) -> tuple[float, float]:
    g1 = 1.1 - 0.1 * i
    g2 = (-1.0) ** i * (0.5 + 0.1 * i)
    theta = 1.0 - 0.1 * i
    dx1 = g1 * x2 + theta * math.cos(x1) + (0.6 - 0.1 * i) * math.sin(t)
    dx2 = g2 * u + theta * x1 * math.sin(x2) + 0.1 * i * math.cos(t)
    return dx1, dx2


def plant_rhs_example2(i: int, x, u: float, t: float) -> np.ndarray:
    """Example 2 agent ``i``: second-order strict-feedback plant with mismatched terms."""
    x1, x2 = _floats(x)
    return np.array(_plant2_core(int(i), x1, x2, float(u), float(t)))


# ---------------------------------------------------------------------------------------------
# (e) Closed-loop networks of the paper's three cases
# ---------------------------------------------------------------------------------------------
#
# Flat state layout (agent-major): y = [block_1, ..., block_5], block_i for agent i (1-based)
# occupying y[(i-1)*B : i*B].
#
#   Example 1 (S1, S2), B = 9:   [x1, x2, xi1, xi2, k, theta_hat_1, theta_hat_2, zeta1, zeta2]
#   Example 2,          B = 11:  [x1, x2, xi1, xi2, k1, k2, theta_hat_1 (1), theta_hat_2 (2),
#                                 zeta1, zeta2]
#
# In S2 agent 1 is the root: its xi stays at [gamma_1, 0] (zero derivative).

EDGES_S1 = ((1, 2), (2, 1), (2, 3), (3, 4), (4, 5), (1, 5))
"""Topology S1 (also Example 2): ``(j, i)`` means agent ``i`` hears agent ``j``."""

EDGES_S2 = ((1, 2), (2, 3), (3, 4), (4, 5), (1, 5))
"""Topology S2: agent 1 hears nobody (root)."""

X0_EXAMPLE1 = np.array(
    [[np.pi / 2, 0.0], [-np.pi / 4, 0.0], [-np.pi / 3, 0.0], [np.pi / 5, 0.0], [-np.pi / 2, 0.0]]
)
X0_EXAMPLE2 = np.array(
    [
        [np.pi, -np.pi / 2],
        [-np.pi / 5, -np.pi / 3],
        [-np.pi, np.pi / 4],
        [-np.pi / 2, np.pi / 5],
        [np.pi / 6, np.pi / 6],
    ]
)

EXAMPLE1_DESIGN = {"c": (4.0, 4.0), "mu": (0.2, 0.2), "rho": 2.0, "lam": (1.0, 2.0)}
EXAMPLE2_DESIGN = {"c": (5.0, 5.0), "mu": (0.5, 0.5), "rho": (1.0, 1.0), "lam": (1.0, 2.0)}


def adjacency(edges) -> np.ndarray:
    """Adjacency matrix ``A`` (0-based array) with ``A[i-1, j-1] = 1`` for each edge ``(j, i)``."""
    a = np.zeros((N_AGENTS, N_AGENTS))
    for j, i in edges:
        a[i - 1, j - 1] = 1.0
    return a


def _check_case(case: str) -> str:
    if case not in CASES:
        raise ValueError(f"unknown case {case!r}; expected one of {CASES}")
    return case


def block_size(case: str) -> int:
    """Number of state entries per agent in the flat layout of ``case``."""
    return 11 if _check_case(case) == "example2" else 9


def case_adjacency(case: str) -> np.ndarray:
    """Adjacency matrix of ``case`` (S2 for ``example1_s2``, S1 otherwise)."""
    return adjacency(EDGES_S2 if _check_case(case) == "example1_s2" else EDGES_S1)


@functools.cache
def _case_graph(case: str) -> tuple:
    """Per agent: ``(neighbours as (j, a_ij) pairs, is_root, gamma_i = lambda_1 / d_i)``."""
    a = case_adjacency(case)
    lam1 = 1.0
    graph = []
    for i in range(N_AGENTS):
        nbrs = tuple((j, float(a[i, j])) for j in range(N_AGENTS) if a[i, j] != 0.0)
        d_i = sum(w for _, w in nbrs)
        graph.append((nbrs, d_i == 0.0, lam1 / d_i if d_i != 0.0 else 0.0))
    return tuple(graph)


def _network_eval(case: str, t: float, y) -> tuple[list[float], list[dict]]:
    """The flat derivative (as a list) and every agent's controller outputs."""
    b = block_size(case)
    graph = _case_graph(case)
    yl = np.asarray(y, dtype=float).tolist()
    t = float(t)
    x1_all = yl[0 : N_AGENTS * b : b]
    dy: list[float] = []
    outs = []
    for idx in range(N_AGENTS):
        nbrs, is_root, gamma = graph[idx]
        s = 0.0
        for j, w in nbrs:
            s += w * x1_all[j]
        blk = yl[idx * b : (idx + 1) * b]
        if case == "example2":
            x1, x2, xi1, xi2, k1, k2, th1, th2a, th2b, zeta1, zeta2 = blk
            out = _general_m2_core(
                x1, x2, xi1, xi2, k1, k2, [th1], [th2a, th2b], zeta1, zeta2, t, s,
                5.0, 5.0, 0.5, 0.5, 1.0, 1.0, 1.0, 2.0, gamma, is_root,
                [math.cos(x1)], [-math.sin(x1)], [x1 * math.sin(x2)],
            )  # fmt: skip
            dx = _plant2_core(idx + 1, x1, x2, out["u"], t)
            dy.extend(dx)
            dy.extend(out["xi_dot"])
            dy.extend(out["k_dot"])
            dy.extend(out["theta_hat_dot"][0])
            dy.extend(out["theta_hat_dot"][1])
            dy.extend(out["zeta_dot"])
        else:
            x1, x2, xi1, xi2, k, th1, th2, zeta1, zeta2 = blk
            out = _known_gain_core(
                x1, x2, xi1, xi2, k, [th1, th2], zeta1, zeta2, t, s,
                4.0, 4.0, 0.2, 0.2, 2.0, 1.0, 2.0, gamma, is_root, [x2, x2**3],
            )  # fmt: skip
            dx = _plant1_core(idx + 1, x1, x2, out["u"], t)
            dy.extend(dx)
            dy.extend(out["xi_dot"])
            dy.append(out["k_dot"])
            dy.extend(out["theta_hat_dot"])
            dy.extend(out["zeta_dot"])
        outs.append(out)
    return dy, outs


def reference_network_rhs(case: str, t: float, y) -> np.ndarray:
    """Closed-loop right-hand side ``y' = F(t, y)`` of ``case`` in the flat layout above.

    ``case`` is one of :data:`CASES`: ``"example1_s1"``, ``"example1_s2"`` (Example 1 with the
    known-first-gain design on S1 / S2; constants ``c = 4, mu = 0.2, rho = 2``) and
    ``"example2"`` (general design on S1; ``c = 5, mu = 0.5, rho = 1``); ``lambda = (1, 2)``.
    Each agent uses ``gamma_i = lambda_1 / d_i`` and only ``s_i = sum_j a_ij x_{j,1}`` from its
    neighbours.
    """
    return np.array(_network_eval(case, t, y)[0])


def reference_network_outputs(case: str, t: float, y) -> dict:
    """Controller signals at ``(t, y)``: ``u`` (5,), ``alpha1`` (5,), ``z`` (5, 2), ``s`` (5,)."""
    _, outs = _network_eval(case, t, y)
    b = block_size(case)
    s = case_adjacency(case) @ np.asarray(y, dtype=float)[0 : N_AGENTS * b : b]
    return {
        "u": np.array([o["u"] for o in outs]),
        "alpha1": np.array([o["alpha1"] for o in outs]),
        "z": np.array([o["z"] for o in outs]),
        "s": s,
    }


def reference_jac_sparsity(case: str) -> np.ndarray:
    """Structural Jacobian sparsity of :func:`reference_network_rhs` (for implicit solvers)."""
    b = block_size(case)
    a = case_adjacency(case)
    mask = np.zeros((N_AGENTS * b, N_AGENTS * b), dtype=bool)
    for i in range(N_AGENTS):
        mask[i * b : (i + 1) * b, i * b : (i + 1) * b] = True
        for j in range(N_AGENTS):
            if a[i, j] != 0.0:
                mask[i * b : (i + 1) * b, j * b] = True
    return mask


def reference_initial_state(case: str, xi1_0=None, gamma1: float | None = None) -> np.ndarray:
    """Initial flat state of ``case``.

    Example 1: ``x(0)`` of the paper, ``xi_{i,1}(0) = xi1_0[i-1]``, ``xi_{i,2}(0) = 0``, all
    adaptive states zero. ``xi1_0`` (5 values) is required for S1 and S2; in S2 ``gamma1`` is
    required and agent 1's reference is ``[gamma1, 0]`` (``xi1_0[0]`` is ignored; 4 values,
    for agents 2..5, are also accepted). Example 2: ``xi(0) = x(0)``, everything else zero
    (``xi1_0`` and ``gamma1`` must be omitted).
    """
    _check_case(case)
    b = block_size(case)
    y0 = np.zeros((N_AGENTS, b))
    if case == "example2":
        if xi1_0 is not None or gamma1 is not None:
            raise ValueError("example2 takes no random initial values")
        y0[:, 0:2] = X0_EXAMPLE2
        y0[:, 2:4] = X0_EXAMPLE2
        return y0.reshape(-1)
    if xi1_0 is None:
        raise ValueError(f"{case} needs xi1_0")
    xi1_0 = np.atleast_1d(np.asarray(xi1_0, dtype=float))
    if case == "example1_s2":
        if gamma1 is None:
            raise ValueError("example1_s2 needs gamma1")
        if xi1_0.shape == (N_AGENTS - 1,):
            xi1_0 = np.concatenate(([gamma1], xi1_0))
        xi1_0 = xi1_0.copy()
        xi1_0[0] = gamma1
    elif gamma1 is not None:
        raise ValueError("gamma1 is only used in example1_s2")
    if xi1_0.shape != (N_AGENTS,):
        raise ValueError("xi1_0 must hold one value per agent")
    y0[:, 0:2] = X0_EXAMPLE1
    y0[:, 2] = xi1_0
    return y0.reshape(-1)


def reference_solution(
    case: str,
    t_eval,
    xi1_0=None,
    gamma1: float | None = None,
    rtol: float = 1e-8,
    atol: float = 1e-10,
    method: str = "LSODA",
    return_solution: bool = False,
):
    """Integrate the closed loop of ``case`` from ``t = 0`` and sample it at ``t_eval``.

    Returns ``x`` of shape ``(len(t_eval), 5, 2)`` (plant states of the five agents); with
    ``return_solution=True`` returns ``(x, y, sol)`` where ``y`` has shape
    ``(len(t_eval), 5 * block_size(case))`` and ``sol`` is SciPy's result object (dense output
    enabled, so ``sol.sol(t)`` evaluates the trajectory anywhere on the interval).
    For ``BDF`` / ``Radau`` the structural Jacobian sparsity is passed to the solver.

    The default ``LSODA`` is deliberate: the early transient contains fast *unstable* phases
    (the Nussbaum gain sweeps through the wrong sign, ``|g N(k)|`` in the thousands), which an
    implicit BDF integrates inaccurately at a given ``rtol`` (errors ~1e-3 at ``t < 1`` with
    ``BDF, rtol=1e-8`` against agreeing ``LSODA`` / ``DOP853`` runs at ``rtol=1e-10``).
    """
    from scipy.integrate import solve_ivp

    t_eval = np.asarray(t_eval, dtype=float)
    y0 = reference_initial_state(case, xi1_0=xi1_0, gamma1=gamma1)
    kwargs = {}
    if method in ("BDF", "Radau"):
        kwargs["jac_sparsity"] = reference_jac_sparsity(case)
    sol = solve_ivp(
        lambda t, y: reference_network_rhs(case, t, y),
        (0.0, float(t_eval[-1])),
        y0,
        method=method,
        t_eval=t_eval,
        rtol=rtol,
        atol=atol,
        dense_output=True,
        **kwargs,
    )
    if not sol.success:
        raise RuntimeError(f"reference integration of {case} failed: {sol.message}")
    b = block_size(case)
    y = sol.y.T
    x = y.reshape(len(t_eval), N_AGENTS, b)[:, :, 0:2].copy()
    if return_solution:
        return x, y, sol
    return x
