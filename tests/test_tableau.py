"""Coefficient checks for the Rosenbrock(-W) tableaus in ``mascot._solver._tableau``.

Three independent kinds of evidence that no coefficient is wrong:

* the classical coefficients ``(alpha, Gamma, b, bhat)`` are recovered from the transformed ones
  and every Rosenbrock order condition up to the claimed order (all rooted trees, so order 5
  is covered too) is checked, for the method and for its embedded method, together with the
  W-method conditions (Jacobian replaced by an arbitrary matrix) up to ``w_order``;
* a small fixed-step NumPy integrator, written here from the stage equations of the
  transformed form, shows the claimed convergence orders on a smooth non-autonomous problem
  (which exercises ``c`` and ``d``), with the exact and with a perturbed Jacobian;
* the stability function and the Prothero-Robinson problem check the stiff behaviour.

Order conditions (Hairer & Wanner, Solving ODEs II, Sec. IV.7): for a rooted tree ``t`` with
density ``gamma(t)``, ``sum_i b_i Phi_i(t) = 1 / gamma(t)``, where ``Phi`` is the Runge-Kutta
elementary weight built with ``alpha`` except that the edge below a vertex with exactly one
child uses ``beta = alpha + Gamma`` (diagonal included). For order <= 3 these are the conditions
of Table IV.7.1: ``sum b_i = 1``, ``sum b_i beta_i' = 1/2 - gamma``, ``sum b_i alpha_i^2 = 1/3``,
``sum b_i beta_ik beta_k' = 1/6 - gamma + gamma^2``. For a W-method every single-child vertex may
instead be an occurrence of the approximate Jacobian (edge weight ``Gamma``); those trees must
have weight zero, and the trees without one must satisfy the conditions with ``alpha`` alone.
"""

from __future__ import annotations

import functools
import importlib.util
import itertools
import pathlib
import sys

import numpy as np
import pytest
import scipy.linalg as sla
from scipy.integrate import solve_ivp


def _load_tableau_module():
    """The tableau module alone: it needs only NumPy, so the JAX-based package is not imported
    unless it already is."""
    if "mascot._solver._tableau" in sys.modules:
        return sys.modules["mascot._solver._tableau"]
    path = pathlib.Path(__file__).resolve().parents[1] / "mascot" / "_solver" / "_tableau.py"
    spec = importlib.util.spec_from_file_location("_mascot_tableau_under_test", path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


tb = _load_tableau_module()
TABLEAUS = [tb.ROS34PW2, tb.ROS34PW3, tb.RODAS4, tb.RODAS5P]
IDS = [t.name for t in TABLEAUS]
TOL = 1e-11  # the coefficients are published to about 16 digits


# --------------------------------------------------------------------------- classical form


def classical(tab):
    """(alpha, Gamma, b, bhat) from the transformed coefficients."""
    inv_gamma = np.diag(np.full(tab.stages, 1.0 / tab.gamma)) - tab.C
    Gamma = np.linalg.inv(inv_gamma)
    return tab.a @ Gamma, Gamma, tab.m @ Gamma, (tab.m - tab.m_error) @ Gamma


def _partitions(n, largest):
    if n == 0:
        yield ()
        return
    for p in range(min(n, largest), 0, -1):
        for rest in _partitions(n - p, p):
            yield (p, *rest)


@functools.cache
def trees(n):
    """All rooted trees with ``n`` vertices; a tree is the sorted tuple of its subtrees."""
    if n == 1:
        return ((),)
    out = set()
    for sizes in _partitions(n - 1, n - 1):
        for kids in itertools.product(*(trees(k) for k in sizes)):
            out.add(tuple(sorted(kids)))
    return tuple(sorted(out))


def n_vertices(t):
    return 1 + sum(n_vertices(k) for k in t)


def density(t):
    return n_vertices(t) * int(np.prod([density(k) for k in t]))


def weight(t, alpha, beta):
    """Rosenbrock elementary weight vector Phi(t)."""
    if not t:
        return np.ones(alpha.shape[0])
    if len(t) == 1:
        return beta @ weight(t[0], alpha, beta)
    return np.prod([alpha @ weight(k, alpha, beta) for k in t], axis=0)


def order_residuals(alpha, Gamma, b, p):
    beta = alpha + Gamma
    return [b @ weight(t, alpha, beta) - 1.0 / density(t) for t in trees(p)]


def rosenbrock_order(alpha, Gamma, b, pmax=6):
    for p in range(1, pmax + 1):
        if max(abs(r) for r in order_residuals(alpha, Gamma, b, p)) > TOL:
            return p - 1
    return pmax


def w_colourings(t):
    """(coloured tree, number of Jacobian vertices); colour True marks a Jacobian vertex."""
    if not t:
        yield (False, ()), 0
        return
    for combo in itertools.product(*(list(w_colourings(k)) for k in t)):
        kids = tuple(c for c, _ in combo)
        marked = sum(n for _, n in combo)
        yield (False, kids), marked
        if len(t) == 1:
            yield (True, kids), marked + 1


def w_weight(ct, alpha, Gamma):
    jac_vertex, kids = ct
    if not kids:
        return np.ones(alpha.shape[0])
    if jac_vertex:
        return Gamma @ w_weight(kids[0], alpha, Gamma)
    return np.prod([alpha @ w_weight(k, alpha, Gamma) for k in kids], axis=0)


def w_order(alpha, Gamma, b, pmax=5):
    for p in range(1, pmax + 1):
        for t in trees(p):
            for ct, marked in w_colourings(t):
                target = 1.0 / density(t) if marked == 0 else 0.0
                if abs(b @ w_weight(ct, alpha, Gamma) - target) > TOL:
                    return p - 1
    return pmax


def stability(alpha, Gamma, b, z):
    """R(z) = 1 + z b^T (I - z beta)^-1 1 for y' = lambda y, z = h lambda."""
    s = b.size
    return 1.0 + z * b @ np.linalg.solve(np.eye(s) - z * (alpha + Gamma), np.ones(s))


def test_tree_enumeration():
    assert [len(trees(n)) for n in range(1, 7)] == [1, 1, 2, 4, 9, 20]
    assert [density(t) for t in trees(3)] == [3, 6]


@pytest.mark.parametrize("tab", TABLEAUS, ids=IDS)
def test_structure(tab):
    s = tab.stages
    for M in (tab.a, tab.C):
        assert M.shape == (s, s)
        assert np.all(np.triu(M) == 0.0)
    for v in (tab.c, tab.d, tab.m, tab.m_error):
        assert v.shape == (s,)
    alpha, Gamma, b, _ = classical(tab)
    assert np.allclose(np.diag(Gamma), tab.gamma, rtol=0, atol=1e-14)
    assert np.all(np.abs(np.triu(alpha)) < 1e-12)
    # c_i = sum_j alpha_ij and d_i = sum_j Gamma_ij tie the non-autonomous terms to the rest.
    np.testing.assert_allclose(alpha.sum(axis=1), tab.c, rtol=0, atol=TOL)
    np.testing.assert_allclose(Gamma.sum(axis=1), tab.d, rtol=0, atol=TOL)
    # stiffly accurate: b is the last row of beta = alpha + Gamma
    last_row = np.allclose(b, (alpha + Gamma)[-1], rtol=0, atol=TOL)
    assert tab.stiffly_accurate == last_row


def test_flags():
    assert tb.ROS34PW2.is_w_method and tb.ROS34PW2.stiffly_accurate
    assert not tb.ROS34PW3.is_w_method and not tb.ROS34PW3.stiffly_accurate
    assert tb.ROS34PW3.w_order == 3
    for tab in (tb.RODAS4, tb.RODAS5P):
        assert not tab.is_w_method and tab.stiffly_accurate
    assert (tb.RODAS4.stages, tb.RODAS5P.stages) == (6, 8)
    assert {name: t.order for name, t in tb.TABLEAUS.items()} == {
        "ROS34PW2": 3,
        "ROS34PW3": 4,
        "RODAS4": 4,
        "RODAS5P": 5,
    }


def test_low_order_conditions_table_iv_7_1():
    """The explicit formulas of Table IV.7.1 (orders 1-4), independent of the tree code."""
    for tab in TABLEAUS:
        alpha, Gamma, b, _ = classical(tab)
        g = tab.gamma
        beta = alpha + Gamma - np.diag(np.diag(Gamma))  # beta_ij, j < i
        bp = beta.sum(axis=1)  # beta_i'
        a = alpha.sum(axis=1)  # alpha_i
        assert abs(b.sum() - 1.0) < TOL
        assert abs(b @ bp - (0.5 - g)) < TOL
        assert abs(b @ a**2 - 1.0 / 3.0) < TOL
        assert abs(b @ beta @ bp - (1.0 / 6.0 - g + g * g)) < TOL
        if tab.order >= 4:
            assert abs(b @ a**3 - 0.25) < TOL
            assert abs(b @ (a * (alpha @ bp)) - (1.0 / 8.0 - g / 3.0)) < TOL
            assert abs(b @ beta @ a**2 - (1.0 / 12.0 - g / 3.0)) < TOL
            assert abs(b @ beta @ beta @ bp - (1.0 / 24.0 - g / 2.0 + 1.5 * g**2 - g**3)) < TOL


@pytest.mark.parametrize("tab", TABLEAUS, ids=IDS)
def test_order_conditions(tab):
    alpha, Gamma, b, bhat = classical(tab)
    for p in range(1, tab.order + 1):
        assert max(abs(r) for r in order_residuals(alpha, Gamma, b, p)) < TOL, p
    for p in range(1, tab.embedded_order + 1):
        assert max(abs(r) for r in order_residuals(alpha, Gamma, bhat, p)) < TOL, p
    # ... and not more than claimed, so the step-size exponent is right.
    assert rosenbrock_order(alpha, Gamma, b) == tab.order
    assert rosenbrock_order(alpha, Gamma, bhat) == tab.embedded_order


@pytest.mark.parametrize("tab", TABLEAUS, ids=IDS)
def test_w_order_conditions(tab):
    alpha, Gamma, b, _ = classical(tab)
    assert w_order(alpha, Gamma, b) == tab.w_order


@pytest.mark.parametrize("tab", TABLEAUS, ids=IDS)
def test_stability_function(tab):
    alpha, Gamma, b, _ = classical(tab)
    s = tab.stages
    r_inf = 1.0 - b @ np.linalg.solve(alpha + Gamma, np.ones(s))
    if tab.stiffly_accurate:
        assert abs(r_inf) < 1e-10  # L-stable
    else:
        assert abs(abs(r_inf) - 0.63) < 0.01  # ROS34PW3: A-stable, R(inf) ~ -0.63
    ys = np.logspace(-3, 6, 300)
    on_axis = max(abs(stability(alpha, Gamma, b, 1j * y)) for y in ys)
    assert on_axis <= 1.0 + 1e-12
    rng = np.random.default_rng(0)
    z = -np.abs(rng.standard_normal(300)) * 10 ** rng.uniform(-2, 5, 300)
    z = z + 1j * rng.standard_normal(300) * 10 ** rng.uniform(-2, 5, 300)
    assert max(abs(stability(alpha, Gamma, b, zz)) for zz in z) <= 1.0


# --------------------------------------------------------------------------- integrator


def rosenbrock_solve(tab, f, jac, ft, y0, t_end, n, *, embedded=False, jac_shift=None):
    """Fixed-step run of the transformed stage equations

    (I/(h gamma) - J) u_i = f(t + c_i h, y + sum_j a_ij u_j) + sum_j (C_ij / h) u_j + h d_i f_t,

    advancing with y + sum m_i u_i (or the embedded y + sum (m_i - m_error_i) u_i).
    """
    h = t_end / n
    y = np.array(y0, dtype=float)
    t = 0.0
    w = tab.m - tab.m_error if embedded else tab.m
    eye = np.eye(y.size)
    for _ in range(n):
        J = jac(t, y) if jac_shift is None else jac(t, y) + jac_shift
        lu = sla.lu_factor(eye / (h * tab.gamma) - J)
        g = ft(t, y)
        u = []
        for i in range(tab.stages):
            yi = y + sum(tab.a[i, j] * u[j] for j in range(i))
            rhs = f(t + tab.c[i] * h, yi) + h * tab.d[i] * g
            rhs = rhs + sum(tab.C[i, j] / h * u[j] for j in range(i))
            u.append(sla.lu_solve(lu, rhs))
        y = y + sum(w[i] * u[i] for i in range(tab.stages))
        t += h
    return y


# A forced van der Pol oscillator (mu = 1) with a time-dependent coefficient, so f_t != 0.
def vdp_f(t, y):
    return np.array(
        [y[1] + 0.3 * np.sin(2 * t) * y[0], (1 - y[0] ** 2) * y[1] - y[0] + 0.5 * np.cos(3 * t)]
    )


def vdp_jac(t, y):
    return np.array([[0.3 * np.sin(2 * t), 1.0], [-2 * y[0] * y[1] - 1.0, 1 - y[0] ** 2]])


def vdp_ft(t, y):
    return np.array([0.6 * np.cos(2 * t) * y[0], -1.5 * np.sin(3 * t)])


Y0, T_END = (2.0, 0.0), 1.0
STEPS = (20, 40, 80)
JAC_SHIFT = np.array([[0.7, -0.4], [0.3, 0.9]])  # a fixed error in the Jacobian


@functools.cache
def vdp_reference():
    sol = solve_ivp(vdp_f, (0.0, T_END), Y0, method="DOP853", rtol=1e-13, atol=1e-13)
    return sol.y[:, -1]


def observed_orders(tab, **kw):
    ref = vdp_reference()
    errs = [
        np.abs(rosenbrock_solve(tab, vdp_f, vdp_jac, vdp_ft, Y0, T_END, n, **kw) - ref).max()
        for n in STEPS
    ]
    return [float(np.log2(errs[k] / errs[k + 1])) for k in range(len(errs) - 1)]


def test_reference_solution():
    radau = solve_ivp(
        vdp_f, (0.0, T_END), Y0, method="Radau", rtol=1e-13, atol=1e-13, jac=vdp_jac
    ).y[:, -1]
    assert np.abs(radau - vdp_reference()).max() < 1e-12


@pytest.mark.parametrize("tab", TABLEAUS, ids=IDS)
def test_convergence_order(tab):
    for p in observed_orders(tab):
        assert abs(p - tab.order) < 0.3, observed_orders(tab)


@pytest.mark.parametrize("tab", TABLEAUS, ids=IDS)
def test_embedded_convergence_order(tab):
    for p in observed_orders(tab, embedded=True):
        assert abs(p - tab.embedded_order) < 0.3, observed_orders(tab, embedded=True)


@pytest.mark.parametrize("tab", TABLEAUS, ids=IDS)
def test_convergence_with_approximate_jacobian(tab):
    orders = observed_orders(tab, jac_shift=JAC_SHIFT)
    if tab.w_order >= 2:
        assert all(abs(p - tab.w_order) < 0.3 for p in orders), orders
    if not tab.is_w_method:
        assert orders[-1] < tab.order - 0.7, orders


# --------------------------------------------------------------------------- stiff sanity

LAMBDA = 1e6


def prothero_robinson(tab, h, y0, t_end=10.0):
    """y' = -lambda (y - sin t) + cos t, exact solution sin t for y0 = 0; errors per step."""
    y, t, errs = y0, 0.0, []
    for _ in range(int(round(t_end / h))):
        scale = 1.0 / (h * tab.gamma) + LAMBDA
        g = LAMBDA * np.cos(t) - np.sin(t)  # f_t
        u = []
        for i in range(tab.stages):
            yi = y + sum(tab.a[i, j] * u[j] for j in range(i))
            ti = t + tab.c[i] * h
            rhs = -LAMBDA * (yi - np.sin(ti)) + np.cos(ti) + h * tab.d[i] * g
            rhs += sum(tab.C[i, j] / h * u[j] for j in range(i))
            u.append(rhs / scale)
        y += sum(tab.m[i] * u[i] for i in range(tab.stages))
        t += h
        errs.append(abs(y - np.sin(t)))
    return np.array(errs)


@pytest.mark.parametrize("tab", TABLEAUS, ids=IDS)
@pytest.mark.parametrize("h", [1.0, 0.5, 0.1])
def test_prothero_robinson(tab, h):
    smooth = prothero_robinson(tab, h, 0.0)
    transient = prothero_robinson(tab, h, 1.0)  # starts off the slow manifold
    assert np.all(np.isfinite(smooth)) and np.all(np.isfinite(transient))
    if tab.stiffly_accurate:
        # L-stable and stiffly accurate: no order reduction to speak of, the layer is gone
        # after one step.
        assert smooth.max() < 1e-6
        assert transient.max() < 1e-3
        assert transient[-1] < 1e-6
    else:
        # R(inf) ~ -0.63: bounded, the layer decays geometrically, visible order reduction.
        assert smooth.max() < 0.05
        assert transient.max() < 1.0
        assert transient[-1] < 0.05
