"""mascot's autodiff controller against independent derivations: a hand-written closed form for
m = 2 (general and known-gain designs) and SymPy for m = 1, 2, 3."""

import jax.numpy as jnp
import numpy as np
import oracles
import pytest
import sympy as sp
from helpers import mascot_control, random_state

import mascot
import mascot._design._backstepping as backstepping

RTOL = 1e-9


def close(a, b, rtol=RTOL):
    a, b = np.asarray(a, float), np.asarray(b, float)
    np.testing.assert_allclose(a, b, rtol=rtol, atol=rtol * max(1.0, float(np.max(np.abs(b)))))


EX2 = mascot.FunctionRegressor((lambda x: jnp.cos(x[:1]), lambda x: x[:1] * jnp.sin(x[1:2])), dim=1)
TWO = mascot.FunctionRegressor(
    (
        lambda x: jnp.stack([jnp.sin(x[0]), x[0] ** 2]),
        lambda x: jnp.stack([x[0] * x[1], jnp.cos(x[1])]),
    ),
    dim=2,
)
TWO_PHI1 = lambda x1: [np.sin(x1), x1**2]  # noqa: E731
TWO_DPHI1 = lambda x1: [np.cos(x1), 2 * x1]  # noqa: E731
TWO_PHI2 = lambda x1, x2: [x1 * x2, np.cos(x2)]  # noqa: E731


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("is_root", [False, True])
@pytest.mark.parametrize("case", ["example2", "p2"])
def test_m2_matches_closed_form(seed, is_root, case):
    rng = np.random.default_rng(seed)
    if case == "example2":
        reg, p = EX2, 1
        phi1, dphi1 = (lambda x1: [np.cos(x1)]), (lambda x1: [-np.sin(x1)])
        phi2 = lambda x1, x2: [x1 * np.sin(x2)]  # noqa: E731
    else:
        reg, p, phi1, dphi1, phi2 = TWO, 2, TWO_PHI1, TWO_DPHI1, TWO_PHI2
    st = random_state(rng, 2, p)
    if is_root:
        st["xi"] = np.array([st["xi"][0], 0.0])
    c, mu, rho, lam = (
        rng.uniform(0.5, 5, 2),
        rng.uniform(0.1, 1, 2),
        rng.uniform(0.5, 2, 2),
        [1.0, 2.0],
    )
    gamma = float(rng.uniform(0.2, 1.0))
    design = mascot.BacksteppingDesign(c, mu, rho)
    got = mascot_control(
        design, reg, c=c, mu=mu, rho=rho, lam=lam, gamma=gamma, is_root=is_root, **st
    )
    ref = oracles.closed_form_m2(
        st["x"],
        st["xi"],
        st["k"],
        st["theta_hat"],
        st["zeta"],
        st["t"],
        st["s"],
        c,
        mu,
        rho,
        lam,
        gamma,
        is_root,
        phi1,
        dphi1,
        phi2,
    )
    close(got.z, ref["z"])
    close(got.alpha[0], ref["alpha1"])
    close(got.u, ref["u"])
    close(got.k_dot, ref["k_dot"])
    close(got.zeta_dot, ref["zeta_dot"])
    close(got.theta_hat_dot[0], ref["theta_hat_dot"][0])
    close(got.theta_hat_dot[1], ref["theta_hat_dot"][1])
    close(got.xi_dot, ref["xi_dot"])


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("is_root", [False, True])
def test_known_gain_first_step_matches_closed_form(seed, is_root):
    """Example 1's design (docs/algorithm.md) is the engine's known-gain option."""
    rng = np.random.default_rng(100 + seed)
    st = random_state(rng, 2, 2, known=1)
    if is_root:
        st["xi"] = np.array([st["xi"][0], 0.0])
    c, mu, lam = [4.0, 3.0], [0.2, 0.3], [1.0, 2.0]
    rho = 2.0
    design = mascot.BacksteppingDesign(c, mu, rho, known_gains=[1.0])
    got = mascot_control(
        design,
        mascot.norrbin_vessel(1).regressor,
        c=c,
        mu=mu,
        rho=rho,
        lam=lam,
        gamma=0.5,
        is_root=is_root,
        **st,
    )
    ref = oracles.known_gain_m2(
        st["x"],
        st["xi"],
        float(st["k"][0]),
        st["theta_hat"][0],
        st["zeta"],
        st["t"],
        st["s"],
        c,
        mu,
        rho,
        lam,
        0.5,
        is_root,
        oracles.example1_phi2,
    )
    close(got.z, ref["z"])
    close(got.alpha[0], ref["alpha1"])
    close(got.u, ref["u"])
    close(got.k_dot[0], ref["k_dot"])
    close(got.theta_hat_dot[0], ref["theta_hat_dot"])
    close(got.zeta_dot, ref["zeta_dot"])
    close(got.xi_dot, ref["xi_dot"])


X = oracles.x_symbols(3)
M3_PHI = [sp.cos(X[0]), X[0] * sp.sin(X[1]), X[1] * sp.cos(X[2])]
M3_REG = mascot.FunctionRegressor(
    (
        lambda x: jnp.cos(x[:1]),
        lambda x: x[:1] * jnp.sin(x[1:2]),
        lambda x: x[1:2] * jnp.cos(x[2:3]),
    ),
    dim=1,
)


@pytest.mark.parametrize(
    ("m", "phi", "reg"),
    [
        (1, [sp.sin(X[0]) + X[0] ** 2], mascot.FunctionRegressor([lambda x: jnp.sin(x) + x**2], 1)),
        (2, M3_PHI[:2], EX2),
        (3, M3_PHI, M3_REG),
    ],
    ids=["m1", "m2", "m3"],
)
@pytest.mark.parametrize("is_root", [False, True])
@pytest.mark.parametrize("batched", [False, True], ids=["one_direction_at_a_time", "batched"])
def test_matches_sympy(m, phi, reg, is_root, batched, monkeypatch):
    # both ways of taking the derivatives of alpha_{l-1}: one direction at a time (orders up
    # to UNROLL_MAX_ORDER) and all directions in one vmap (higher orders)
    if batched:
        monkeypatch.setattr(backstepping, "UNROLL_MAX_ORDER", 0)
    ctrl = oracles.sympy_controller(m, 1, phi, is_root=is_root)
    rng = np.random.default_rng(7 * m + is_root)
    for _ in range(4):
        st = random_state(rng, m, 1, scale=0.7)
        if is_root:
            st["xi"] = np.concatenate([st["xi"][:1], np.zeros(m - 1)])
        c, mu, rho = rng.uniform(0.5, 3, m), rng.uniform(0.1, 1, m), rng.uniform(0.5, 2, m)
        lam = mascot.binomial_lambda(m)
        design = mascot.BacksteppingDesign(c, mu, rho)
        got = mascot_control(
            design, reg, c=c, mu=mu, rho=rho, lam=lam, gamma=0.7, is_root=is_root, **st
        )
        ref = ctrl(
            st["x"],
            st["xi"],
            st["k"],
            st["theta_hat"],
            st["zeta"],
            st["t"],
            st["s"],
            c,
            mu,
            rho,
            lam,
            0.7,
        )
        close(got.z, ref["z"], 1e-8)
        close(got.alpha, ref["alpha"], 1e-8)
        close(got.k_dot, ref["k_dot"], 1e-8)
        close(got.zeta_dot, ref["zeta_dot"], 1e-8)
        for a, b in zip(got.theta_hat_dot, ref["theta_hat_dot"], strict=True):
            close(a, b, 1e-8)
        close(got.xi_dot, ref["xi_dot"], 1e-8)


def test_controller_is_sensitive_to_each_design_constant():
    """The oracle comparisons above would be vacuous if the constants did not matter."""
    rng = np.random.default_rng(3)
    st = random_state(rng, 2, 1)
    base = dict(c=[2.0, 3.0], mu=[0.5, 0.5], rho=[1.0, 1.0], lam=[1.0, 2.0], gamma=0.5)
    design = mascot.BacksteppingDesign(base["c"], base["mu"], base["rho"])
    u0 = float(mascot_control(design, EX2, **base, **st).u)
    for key, new in (("c", [2.0, 3.5]), ("lam", [1.0, 2.5]), ("gamma", 0.6)):
        changed = dict(base, **{key: new})
        d = mascot.BacksteppingDesign(changed["c"], changed["mu"], changed["rho"])
        assert float(mascot_control(d, EX2, **changed, **st).u) != pytest.approx(u0, rel=1e-6)


class _ByDivision(mascot.AbstractEpsilon):
    """A schedule that keeps the default ``reciprocal`` (``1 / epsilon(t)``)."""

    inner: mascot.AbstractEpsilon

    def __call__(self, t):
        return self.inner(t)

    def integral(self):
        return self.inner.integral()


@pytest.mark.parametrize(
    "epsilon",
    [mascot.ExponentialDecay(rate=0.3, scale=2.0), mascot.RationalDecay(rate=0.4, scale=0.5)],
    ids=["exponential", "rational"],
)
def test_closed_form_reciprocal_of_epsilon(epsilon):
    """The closed forms of ``1/epsilon`` give the controller of ``tanh(eta z / epsilon)``
    (the default, by division), with its time derivatives up to m = 3."""
    ts = jnp.linspace(0.0, 50.0, 11)
    close(epsilon.reciprocal(ts) * epsilon(ts), np.ones(11), 1e-14)
    rng = np.random.default_rng(11)
    for _ in range(3):
        st = random_state(rng, 3, 1, scale=0.7)
        c, mu, rho = rng.uniform(0.5, 3, 3), rng.uniform(0.1, 1, 3), rng.uniform(0.5, 2, 3)
        kw = dict(c=c, mu=mu, rho=rho, lam=mascot.binomial_lambda(3), gamma=0.7, **st)
        got = mascot_control(mascot.BacksteppingDesign(c, mu, rho, epsilon=epsilon), M3_REG, **kw)
        ref = mascot_control(
            mascot.BacksteppingDesign(c, mu, rho, epsilon=_ByDivision(epsilon)), M3_REG, **kw
        )
        assert not np.allclose(ref.alpha, 0.0)
        for name in ("z", "alpha", "k_dot", "zeta_dot", "xi_dot"):
            close(getattr(got, name), getattr(ref, name), 1e-11)
