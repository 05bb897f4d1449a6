"""Self-consistency tests of the reference implementations in `oracles.py`.

These tests do not use the `mascot` package: they check the hand-derived closed forms
against an independent SymPy derivation, and every time derivative that the controller
builds (`varpi`, `alpha'`) against finite differences along the exact flow.
"""

from __future__ import annotations

import math

import numpy as np
import oracles
import pytest
import sympy as sp
from scipy.integrate import solve_ivp

X1, X2, X3 = sp.symbols("x1 x2 x3")

# Regressor families used for the m = 2 cross-checks: (p, sympy exprs, phi1, dphi1, phi2).
REGRESSORS_M2 = {
    "example2": (
        1,
        [sp.cos(X1), X1 * sp.sin(X2)],
        lambda a: np.array([math.cos(a)]),
        lambda a: np.array([-math.sin(a)]),
        lambda a, b: np.array([a * math.sin(b)]),
    ),
    "p2": (
        2,
        [[sp.cos(X1), X1**2], [X1 * sp.sin(X2), X2**3]],
        lambda a: np.array([math.cos(a), a * a]),
        lambda a: np.array([-math.sin(a), 2.0 * a]),
        lambda a, b: np.array([a * math.sin(b), b**3]),
    ),
    "example1_like": (
        2,
        [[sp.Integer(0), sp.Integer(0)], [X2, X2**3]],
        lambda a: np.zeros(2),
        lambda a: np.zeros(2),
        lambda a, b: np.array([b, b**3]),
    ),
}


def random_state(rng: np.random.Generator, m: int, p: int) -> dict:
    """A random controller state and random design constants for order `m`."""
    return {
        "x": rng.normal(0.0, 1.0, m),
        "xi": rng.normal(0.0, 1.0, m),
        "k": rng.uniform(-3.0, 3.0, m),
        "theta_hat": [rng.normal(0.0, 1.0, ell + p) for ell in range(m)],
        "zeta": rng.uniform(0.0, 2.0, m),
        "t": float(rng.uniform(0.0, 30.0)),
        "s": float(rng.normal(0.0, 2.0)),
        "c": rng.uniform(0.5, 5.0, m),
        "mu": rng.uniform(0.1, 2.0, m),
        "rho": rng.uniform(0.1, 3.0, m),
        "lam": rng.uniform(0.5, 3.0, m),
        "gamma": float(rng.uniform(0.2, 2.0)),
    }


def call_sympy(ctrl, st: dict) -> dict:
    return ctrl(
        st["x"],
        st["xi"],
        st["k"],
        st["theta_hat"],
        st["zeta"],
        st["t"],
        st["s"],
        st["c"],
        st["mu"],
        st["rho"],
        st["lam"],
        st["gamma"],
    )


def call_closed(st: dict, is_root: bool, phi1, dphi1, phi2) -> dict:
    return oracles.closed_form_m2(
        st["x"],
        st["xi"],
        st["k"],
        (st["theta_hat"][0], st["theta_hat"][1]),
        st["zeta"],
        st["t"],
        st["s"],
        st["c"],
        st["mu"],
        st["rho"],
        st["lam"],
        st["gamma"],
        is_root,
        phi1,
        dphi1,
        phi2,
    )


def assert_close(actual, desired, rtol=1e-10, what=""):
    """Elementwise relative agreement, with an absolute floor scaled to the array's size."""
    actual = np.atleast_1d(np.asarray(actual, dtype=float))
    desired = np.atleast_1d(np.asarray(desired, dtype=float))
    scale = max(1.0, float(np.max(np.abs(desired))))
    np.testing.assert_allclose(actual, desired, rtol=rtol, atol=rtol * scale, err_msg=what)


def five_point(f, h: float):
    """Fourth-order central difference at 0 of a function of one step size."""
    return (-f(2 * h) + 8 * f(h) - 8 * f(-h) + f(-2 * h)) / (12 * h)


def assert_matches_difference_quotient(analytic, f, rtol, steps=(1e-3, 1e-4, 1e-5, 1e-6), what=""):
    """`analytic` agrees with a five-point difference quotient of `f` for some step.

    The closed loop is steep (slopes ~ zeta eta^2 |N(k)| / eps), so no single step size balances
    truncation and rounding error at every random state; a wrong derivative fails at all steps.
    """
    analytic = np.atleast_1d(np.asarray(analytic, dtype=float))
    errors = []
    for h in steps:
        fd = np.atleast_1d(np.asarray(five_point(f, h), dtype=float))
        scale = np.maximum(np.abs(analytic), 1.0)
        errors.append(float(np.max(np.abs(fd - analytic) / scale)))
    assert min(errors) < rtol, f"{what}: analytic {analytic}, relative errors {errors}"


# ---------------------------------------------------------------------------------------------
# (a) vs (b): the hand-derived m = 2 controller against the SymPy derivation
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize("family", sorted(REGRESSORS_M2))
@pytest.mark.parametrize("is_root", [False, True])
def test_closed_form_m2_matches_sympy(family, is_root):
    p, exprs, phi1, dphi1, phi2 = REGRESSORS_M2[family]
    ctrl = oracles.sympy_controller(2, p, exprs, is_root=is_root)
    rng = np.random.default_rng(11 + 2 * sorted(REGRESSORS_M2).index(family) + int(is_root))
    for _ in range(25):
        st = random_state(rng, 2, p)
        ref = call_sympy(ctrl, st)
        got = call_closed(st, is_root, phi1, dphi1, phi2)
        assert_close(got["z"], ref["z"], what="z")
        assert_close(got["alpha1"], ref["alpha"][0], what="alpha1")
        assert_close(got["u"], ref["u"], what="u")
        assert_close(got["u"], ref["alpha"][1], what="u vs alpha_2")
        assert_close(got["v"], ref["v"], what="v")
        assert_close(got["phibar2"], ref["phibar"][1], what="phibar2")
        assert_close(got["eta2"], ref["eta"][1], what="eta2")
        assert_close(got["varpi1"], ref["varpi"][0], what="varpi1")
        assert_close(got["dalpha1"]["x1"], ref["dalpha_dx"][0][0], what="dalpha1/dx1")
        assert_close(got["k_dot"], ref["k_dot"], what="k_dot")
        for ell in range(2):
            assert_close(got["theta_hat_dot"][ell], ref["theta_hat_dot"][ell], what="th_dot")
        assert_close(got["zeta_dot"], ref["zeta_dot"], what="zeta_dot")
        assert_close(got["xi_dot"], ref["xi_dot"], what="xi_dot")
        if is_root:
            assert np.all(got["xi_dot"] == 0.0)
        assert ref["eta"][0] == 1.0
        assert_close(ref["phibar"][0], phi1(st["x"][0]), what="phibar_1 = phi_1")


def test_closed_form_partials_by_finite_differences():
    """Each hand-written partial of alpha_1 against a fourth-order central difference."""
    p, _, phi1, dphi1, phi2 = REGRESSORS_M2["p2"]
    rng = np.random.default_rng(5)
    for _ in range(10):
        st = random_state(rng, 2, p)
        st["t"] = float(rng.uniform(0.0, 10.0))
        base = call_closed(st, False, phi1, dphi1, phi2)

        def alpha_at(field, index, h, st=st):
            st2 = {
                key: (np.array(val, copy=True) if key != "theta_hat" else val)
                for key, val in st.items()
            }
            st2["theta_hat"] = [np.array(th, copy=True) for th in st["theta_hat"]]
            if field == "t":
                st2["t"] = st["t"] + h
            elif field == "theta_hat1":
                st2["theta_hat"][0][index] += h
            else:
                st2[field][index] += h
            return call_closed(st2, False, phi1, dphi1, phi2)["alpha1"]

        checks = [
            ("x", 0, base["dalpha1"]["x1"]),
            ("xi", 0, base["dalpha1"]["xi1"]),
            ("xi", 1, base["dalpha1"]["xi2"]),
            ("k", 0, base["dalpha1"]["k1"]),
            ("zeta", 0, base["dalpha1"]["zeta1"]),
            ("t", 0, base["dalpha1"]["t"]),
        ] + [("theta_hat1", j, base["dalpha1"]["theta_hat1"][j]) for j in range(p)]
        for field, index, analytic in checks:
            assert_matches_difference_quotient(
                analytic,
                lambda h, f=field, i=index: alpha_at(f, i, h),
                rtol=1e-8,
                what=f"d alpha1 / d {field}[{index}]",
            )
        # Derivatives with respect to step-2 states vanish.
        for field in ("x", "k", "zeta"):
            assert alpha_at(field, 1, 0.3) == base["alpha1"]


# ---------------------------------------------------------------------------------------------
# (b) for m = 1 against the formula written out
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize("is_root", [False, True])
def test_sympy_m1_hand_formula(is_root):
    ctrl = oracles.sympy_controller(1, 2, [[sp.sin(X1), X1**2]], is_root=is_root)
    rng = np.random.default_rng(21 + int(is_root))
    for _ in range(20):
        st = random_state(rng, 1, 2)
        ref = call_sympy(ctrl, st)
        x1, xi1, k1, zeta1 = st["x"][0], st["xi"][0], st["k"][0], st["zeta"][0]
        th = st["theta_hat"][0]
        phi = np.array([math.sin(x1), x1**2])
        eps = math.exp(-0.05 * st["t"])
        xi1_dot = 0.0 if is_root else st["gamma"] * st["s"] - st["lam"][0] * xi1
        z1 = x1 - xi1
        v1 = st["c"][0] * z1 + th @ phi + zeta1 * math.tanh(z1 / eps) - xi1_dot
        u = k1**2 * math.cos(k1) * v1
        assert_close(ref["z"], [z1])
        assert_close(ref["v"], [v1])
        assert_close(ref["u"], u)
        assert_close(ref["alpha"], [u])
        assert_close(ref["k_dot"], [v1 * z1])
        assert_close(ref["theta_hat_dot"][0], st["rho"][0] * phi * z1)
        assert_close(ref["zeta_dot"], [st["mu"][0] * z1 * math.tanh(z1 / eps)])
        assert_close(ref["xi_dot"], [xi1_dot])
        assert ref["varpi"].shape == (0,)
        assert ref["eta"].tolist() == [1.0]


# ---------------------------------------------------------------------------------------------
# varpi and alpha' as time derivatives along the flow
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize("family", ["example2", "p2"])
def test_closed_form_varpi_is_time_derivative_of_alpha1(family):
    """d alpha_1/dt along the closed-loop flow = d alpha_1/d x1 * x1' + varpi_1."""
    p, _, phi1, dphi1, phi2 = REGRESSORS_M2[family]
    rng = np.random.default_rng(31)
    for is_root in (False, True):
        for _ in range(10):
            st = random_state(rng, 2, p)
            st["t"] = float(rng.uniform(0.0, 10.0))
            base = call_closed(st, is_root, phi1, dphi1, phi2)
            x1_dot = float(rng.normal(0.0, 2.0))  # any plant derivative of x1
            x_dot = np.array([x1_dot, float(rng.normal())])

            def alpha_along(h, st=st, base=base, x_dot=x_dot, is_root=is_root):
                th_dot = base["theta_hat_dot"]
                return call_closed(
                    {
                        **st,
                        "x": st["x"] + h * x_dot,
                        "xi": st["xi"] + h * base["xi_dot"],
                        "k": st["k"] + h * base["k_dot"],
                        "theta_hat": [st["theta_hat"][j] + h * th_dot[j] for j in range(2)],
                        "zeta": st["zeta"] + h * base["zeta_dot"],
                        "t": st["t"] + h,
                    },
                    is_root,
                    phi1,
                    dphi1,
                    phi2,
                )["alpha1"]

            analytic = base["dalpha1"]["x1"] * x1_dot + base["varpi1"]
            assert_matches_difference_quotient(
                analytic, alpha_along, rtol=1e-8, what=f"{family} root={is_root}"
            )


def test_sympy_m3_varpi_are_time_derivatives():
    """For m = 3: d alpha_l/dt along the flow = sum_p d alpha_l/d x_p x_p' + varpi_l, l = 1, 2."""
    exprs = [sp.cos(X1), X1 * sp.sin(X2), X1 * X2 * X3]
    ctrl = oracles.sympy_controller(3, 1, exprs)
    assert ctrl.derive_seconds < 60.0
    rng = np.random.default_rng(41)
    for _ in range(8):
        st = random_state(rng, 3, 1)
        st["t"] = float(rng.uniform(0.0, 10.0))
        base = call_sympy(ctrl, st)
        x_dot = rng.normal(0.0, 2.0, 3)

        def alpha_along(h, st=st, base=base, x_dot=x_dot):
            th_dot = base["theta_hat_dot"]
            moved = {
                **st,
                "x": st["x"] + h * x_dot,
                "xi": st["xi"] + h * base["xi_dot"],
                "k": st["k"] + h * base["k_dot"],
                "theta_hat": [st["theta_hat"][j] + h * th_dot[j] for j in range(3)],
                "zeta": st["zeta"] + h * base["zeta_dot"],
                "t": st["t"] + h,
            }
            return call_sympy(ctrl, moved)["alpha"]

        for ell in (1, 2):
            analytic = base["dalpha_dx"][ell - 1] @ x_dot[:ell] + base["varpi"][ell - 1]
            assert_matches_difference_quotient(
                analytic, lambda h, ell=ell: alpha_along(h)[ell - 1], rtol=1e-8, what=f"varpi_{ell}"
            )
        # Structure of step 3.
        assert [len(pb) for pb in base["phibar"]] == [1, 2, 3]
        assert_close(base["eta"][2], math.sqrt(1.0 + np.sum(base["dalpha_dx"][1] ** 2)))
        assert_close(base["phibar"][2][:2], base["dalpha_dx"][1] * st["x"][1:3])


def test_known_gain_alpha_dot_by_finite_differences():
    """Example 1's alpha' is the exact derivative of alpha along the known flow x1' = x2."""
    phi2 = oracles.example1_phi2
    rng = np.random.default_rng(51)
    for is_root in (False, True):
        for _ in range(15):
            st = random_state(rng, 2, 2)
            st["t"] = float(rng.uniform(0.0, 10.0))
            args = dict(c=st["c"], mu=st["mu"], rho=1.3, lam=st["lam"], gamma=st["gamma"])
            base = oracles.known_gain_m2(
                st["x"], st["xi"], 0.7, st["theta_hat"][1][:2], st["zeta"], st["t"], st["s"],
                is_root=is_root, phi2=phi2, **args,
            )  # fmt: skip

            def alpha_along(h, st=st, base=base, args=args, is_root=is_root):
                x = st["x"] + h * np.array([st["x"][1], 0.0])
                return oracles.known_gain_m2(
                    x, st["xi"] + h * base["xi_dot"], 0.7, st["theta_hat"][1][:2],
                    st["zeta"] + h * base["zeta_dot"], st["t"] + h, st["s"],
                    is_root=is_root, phi2=phi2, **args,
                )["alpha1"]  # fmt: skip

            assert_matches_difference_quotient(base["alpha1_dot"], alpha_along, rtol=1e-8)


def test_known_gain_matches_symbolic_derivation():
    """Example 1's design against a short SymPy derivation of the same formulas."""
    x1, x2, xi1, xi2, k, z1s, z2s, t, s = sp.symbols("x1 x2 xi1 xi2 k zeta1 zeta2 t s")
    c1, c2, mu1, mu2, lam1, lam2, gamma, rho = sp.symbols("c1 c2 mu1 mu2 lam1 lam2 gamma rho")
    th = sp.symbols("th1 th2")
    eps = sp.exp(-t / 20)
    phi2 = [x2, x2**3]
    alpha = -c1 * (x1 - xi1) - z1s * sp.tanh((x1 - xi1) / eps) + xi2
    laws = {
        xi1: xi2,
        xi2: gamma * s - lam1 * xi1 - lam2 * xi2,
        z1s: mu1 * (x1 - xi1) * sp.tanh((x1 - xi1) / eps),
        x1: x2,
    }
    alpha_dot = sp.diff(alpha, t) + sum(sp.diff(alpha, var) * law for var, law in laws.items())
    z2 = x2 - alpha
    v = c2 * z2 + th[0] * phi2[0] + th[1] * phi2[1] + z2s * sp.tanh(z2 / eps) - alpha_dot
    outs = [alpha, alpha_dot, k**2 * sp.cos(k) * v, v * z2, rho * phi2[0] * z2, rho * phi2[1] * z2]
    args = [x1, x2, xi1, xi2, k, th[0], th[1], z1s, z2s, t, s, c1, c2, mu1, mu2, lam1, lam2]
    f = sp.lambdify([*args, gamma, rho], outs, modules="numpy")
    rng = np.random.default_rng(61)
    for _ in range(20):
        st = random_state(rng, 2, 2)
        kk, rr = float(rng.uniform(-3, 3)), float(rng.uniform(0.5, 3))
        thv = st["theta_hat"][1][:2]
        ref = f(
            *st["x"], *st["xi"], kk, *thv, *st["zeta"], st["t"], st["s"],
            *st["c"], *st["mu"], *st["lam"], st["gamma"], rr,
        )  # fmt: skip
        got = oracles.known_gain_m2(
            st["x"], st["xi"], kk, thv, st["zeta"], st["t"], st["s"], st["c"], st["mu"], rr,
            st["lam"], st["gamma"], False, oracles.example1_phi2,
        )  # fmt: skip
        assert_close(got["alpha1"], ref[0])
        assert_close(got["alpha1_dot"], ref[1])
        assert_close(got["u"], ref[2])
        assert_close(got["k_dot"], ref[3])
        assert_close(got["theta_hat_dot"], ref[4:6])
        eps = math.exp(-0.05 * st["t"])
        z = got["z"]
        assert_close(got["zeta_dot"], st["mu"] * z * np.tanh(z / eps))


def test_varpi_along_exact_closed_loop_trajectory():
    """Integrate the Example 2 network from a random state and differentiate alpha_1 in time.

    The exact flow is obtained by separate high-accuracy integrations to t0 +- h, t0 +- 2h, so
    the check uses the true plant derivative x1' (with its unknown gains and disturbances).
    """
    case = "example2"
    b = oracles.block_size(case)
    rng = np.random.default_rng(71)
    y0 = rng.normal(0.0, 0.5, 5 * b)
    for idx in range(5):
        y0[idx * b + 4 : idx * b + 6] = rng.uniform(-2.0, 2.0, 2)  # k
        y0[idx * b + 9 : idx * b + 11] = rng.uniform(0.0, 1.0, 2)  # zeta
    t0 = 1.7

    def flow(dt):
        sol = solve_ivp(
            lambda t, y: oracles.reference_network_rhs(case, t, y),
            (t0, t0 + dt),
            y0,
            method="DOP853",
            rtol=1e-13,
            atol=1e-13,
        )
        assert sol.success
        return sol.y[:, -1]

    def alpha1_along(dt):
        return oracles.reference_network_outputs(case, t0 + dt, flow(dt))["alpha1"]

    dy = oracles.reference_network_rhs(case, t0, y0)
    a = oracles.case_adjacency(case)
    blk = y0.reshape(5, b)
    analytic = np.empty(5)
    for idx in range(5):
        row = blk[idx]
        out = oracles.closed_form_m2(
            row[0:2], row[2:4], row[4:6], (row[6:7], row[7:9]), row[9:11], t0, a[idx] @ blk[:, 0],
            (5.0, 5.0), (0.5, 0.5), (1.0, 1.0), (1.0, 2.0), 1.0 / a[idx].sum(), False,
            oracles.example2_phi1, oracles.example2_dphi1, oracles.example2_phi2,
        )  # fmt: skip
        analytic[idx] = out["dalpha1"]["x1"] * dy[idx * b] + out["varpi1"]
    assert_matches_difference_quotient(
        analytic, alpha1_along, rtol=1e-7, steps=(1e-3, 3e-4, 1e-4), what="exact flow"
    )


# ---------------------------------------------------------------------------------------------
# (d) plants and (e) networks
# ---------------------------------------------------------------------------------------------


def test_plant_example1_is_norrbin_model():
    rng = np.random.default_rng(81)
    for i in range(1, 6):
        prm = oracles.example1_params(i)
        assert (prm["T"] < 0) == (i % 2 == 1)
        for _ in range(5):
            x, u, t = rng.normal(size=2), float(rng.normal()), float(rng.uniform(0, 30))
            dx = oracles.plant_rhs_example1(i, x, u, t)
            assert dx[0] == x[1]
            lhs = prm["T"] * dx[1] + x[1] + prm["W"] * x[1] ** 3
            assert_close(lhs, prm["M"] * u + 0.2 * i * math.cos(t), rtol=1e-12)


def test_plant_example2_parameters():
    rng = np.random.default_rng(91)
    for i in range(1, 6):
        x, u, t = rng.normal(size=2), float(rng.normal()), float(rng.uniform(0, 30))
        g1, g2, th = 1.1 - 0.1 * i, (-1) ** i * (0.5 + 0.1 * i), 1 - 0.1 * i
        want = [
            g1 * x[1] + th * math.cos(x[0]) + (0.6 - 0.1 * i) * math.sin(t),
            g2 * u + th * x[0] * math.sin(x[1]) + 0.1 * i * math.cos(t),
        ]
        assert_close(oracles.plant_rhs_example2(i, x, u, t), want, rtol=1e-13)


def test_topologies():
    a1 = oracles.case_adjacency("example1_s1")
    a2 = oracles.case_adjacency("example1_s2")
    assert a1.sum(axis=1).tolist() == [1, 1, 1, 1, 2]
    assert a2.sum(axis=1).tolist() == [0, 1, 1, 1, 2]
    assert a1[1, 0] == 1 and a1[0, 1] == 1 and a1[4, 0] == 1 and a2[0].sum() == 0
    assert np.array_equal(oracles.case_adjacency("example2"), a1)


@pytest.mark.parametrize("case", oracles.CASES)
def test_network_rhs_sparsity_and_root(case):
    b = oracles.block_size(case)
    rng = np.random.default_rng(101)
    if case == "example2":
        y0 = oracles.reference_initial_state(case)
        assert np.array_equal(y0[2::b], y0[0::b]) and np.array_equal(y0[3::b], y0[1::b])
    else:
        kw = {"gamma1": 0.4} if case == "example1_s2" else {}
        y0 = oracles.reference_initial_state(case, xi1_0=[0.1, 0.2, 0.3, 0.4, 0.5], **kw)
        if case == "example1_s2":
            assert y0[2] == 0.4
    y = y0 + rng.normal(0.0, 0.3, y0.size)
    if case == "example1_s2":
        y[2:4] = [0.4, 0.0]
    f0 = oracles.reference_network_rhs(case, 2.0, y)
    if case == "example1_s2":
        assert f0[2] == 0.0 and f0[3] == 0.0
    mask = oracles.reference_jac_sparsity(case)
    for col in range(y.size):
        yp = y.copy()
        yp[col] += 1e-6
        changed = oracles.reference_network_rhs(case, 2.0, yp) != f0
        assert not np.any(changed & ~mask[:, col]), f"column {col} outside the sparsity"


def test_reference_solution_short_horizon():
    """The default solver agrees with a tight explicit run; shape (len(t_eval), 5, 2).

    Example 1 is kept to its first 10 ms: right after that its transient turns violent (the
    Nussbaum gains sweep, |u| reaches thousands) and every solver needs ~1e5 evaluations.
    """
    xi1_0 = [0.3, -0.2, 0.5, -1.0, 0.9]
    for case, horizon, kw in (
        ("example2", 0.5, {}),
        ("example1_s1", 0.01, {"xi1_0": xi1_0}),
        ("example1_s2", 0.01, {"xi1_0": xi1_0, "gamma1": 0.6}),
    ):
        t_eval = np.linspace(0.0, horizon, 11)
        xa, ya, _ = oracles.reference_solution(case, t_eval, return_solution=True, **kw)
        xb = oracles.reference_solution(case, t_eval, rtol=1e-11, atol=1e-13, method="DOP853", **kw)
        assert xa.shape == (11, 5, 2)
        np.testing.assert_allclose(xa, xb, rtol=1e-5, atol=1e-5)
        x0 = oracles.X0_EXAMPLE2 if case == "example2" else oracles.X0_EXAMPLE1
        np.testing.assert_allclose(xa[0], x0, rtol=1e-14, atol=1e-14)
        b = oracles.block_size(case)
        if case == "example1_s2":
            np.testing.assert_allclose(ya[:, 2:4], np.tile([0.6, 0.0], (11, 1)), atol=1e-14)
        else:
            assert np.all(np.abs(ya[1:, 2::b] - ya[0, 2::b]) > 0.0)  # references move
