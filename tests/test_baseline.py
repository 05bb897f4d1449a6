"""The known-gain baseline (`BacksteppingDesign(controller="known_gains")`): the paper's
backstepping given each agent's true gains, `alpha_l = -v_l / g_l` at every adaptive step, no
Nussbaum gain and no `k` state.

Its controller against a closed form of order 2 written out by hand and against a SymPy
derivation for orders 1 to 3; its state layout; the paper's controller unchanged by the option;
a short baseline run of Example 2; and the scenario key `design.controller` with its errors."""

import math

import jax.numpy as jnp
import numpy as np
import oracles
import pytest
import sympy as sp
from helpers import (
    BAD_SCENARIOS,
    SCENARIOS,
    constants,
    pack_state,
    random_state,
    run_cli,
    scenario_document,
)

import mascot
from mascot._design._backstepping import control
from mascot._design._layout import StateLayout
from mascot._network import ClosedLoop
from mascot._scenario._load import load_scenario, scenario_from_dict

RTOL = 1e-10
RATE = 0.05  # epsilon(t) = exp(-RATE t), the default schedule


def close(a, b, rtol=RTOL):
    a, b = np.asarray(a, float), np.asarray(b, float)
    np.testing.assert_allclose(a, b, rtol=rtol, atol=rtol * max(1.0, float(np.max(np.abs(b)))))


def baseline_control(design, regressor, st, *, c, mu, rho, lam, gamma, is_root, g):
    """mascot's controller of one agent at one instant (`st` from `random_state`, whose `k` the
    baseline's layout has no room for)."""
    m = regressor.order
    layout = design.layout(m, regressor.dim)
    w = pack_state(layout, st["x"], st["xi"], [], st["zeta"], st["theta_hat"])
    const = constants(m, c, mu, rho, lam, gamma, is_root, g)
    return control(
        design, layout, regressor, const, w, jnp.asarray(float(st["t"])), jnp.asarray(st["s"])
    )


# -- (1) the controller against a closed form ---------------------------------------------------


def closed_form_baseline_m2(st, c, mu, rho, lam, gamma, is_root, g, phi1, dphi1, phi2) -> dict:
    """The baseline of order 2 without known-gain steps, by hand.

    `alpha_1 = -v_1 / g_1`, `v_1 = c_1 z_1 + theta_hat_1^T phi_1 + zeta_1 tanh(z_1 E) - xi'_1`
    with `E = 1/epsilon = exp(RATE t)`; `u = alpha_2 = -v_2 / g_2`,
    `v_2 = c_2 z_2 + theta_hat_2^T phibar_2 + zeta_2 eta_2 tanh(eta_2 z_2 E) - varpi_1`, where
    `varpi_1` is `d alpha_1/dt` along `xi'`, `zeta'_1`, `theta_hat'_1` and explicit `t`,
    `phibar_2 = [a_x x_2, phi_2 - a_x phi_1]` and `eta_2 = sqrt(1 + a_x^2)` with
    `a_x = d alpha_1/d x_1`."""
    x1, x2 = st["x"]
    xi1, xi2 = st["xi"]
    zeta1, zeta2 = st["zeta"]
    th1, th2 = (np.asarray(v, float) for v in st["theta_hat"])
    t, s = st["t"], st["s"]
    E = math.exp(RATE * t)
    dE = RATE * E  # d(1/epsilon)/dt
    nonroot = 0.0 if is_root else 1.0
    xid = np.array([xi2, gamma * s - lam[0] * xi1 - lam[1] * xi2]) * nonroot
    P1, dP1, P2 = (np.asarray(v, float) for v in (phi1(x1), dphi1(x1), phi2(x1, x2)))
    # step 1
    z1 = x1 - xi1
    T1 = math.tanh(z1 * E)
    S1 = 1.0 - T1**2  # sech^2(z1 E)
    v1 = c[0] * z1 + th1 @ P1 + zeta1 * T1 - xid[0]
    alpha1 = -v1 / g[0]
    zeta1_dot, th1_dot = mu[0] * z1 * T1, rho[0] * P1 * z1
    # the partial derivatives of alpha_1 (xi'_1 = nonroot * xi_2)
    a_x1 = -(c[0] + th1 @ dP1 + zeta1 * S1 * E) / g[0]
    a_xi1 = (c[0] + zeta1 * S1 * E) / g[0]
    a_xi2 = nonroot / g[0]
    a_zeta1 = -T1 / g[0]
    a_th1 = -P1 / g[0]
    a_t = -zeta1 * S1 * z1 * dE / g[0]
    varpi1 = a_xi1 * xid[0] + a_xi2 * xid[1] + a_zeta1 * zeta1_dot + a_th1 @ th1_dot + a_t
    # step 2
    z2 = x2 - alpha1
    eta2 = math.sqrt(1.0 + a_x1**2)
    T2 = math.tanh(eta2 * z2 * E)
    phibar2 = np.concatenate([[a_x1 * x2], P2 - a_x1 * P1])
    v2 = c[1] * z2 + th2 @ phibar2 + zeta2 * eta2 * T2 - varpi1
    u = -v2 / g[1]
    return {
        "z": [z1, z2],
        "alpha": [alpha1, u],
        "u": u,
        "zeta_dot": [zeta1_dot, mu[1] * eta2 * z2 * T2],
        "theta_hat_dot": (th1_dot, rho[1] * phibar2 * z2),
        "xi_dot": xid,
    }


EX2 = mascot.FunctionRegressor((lambda x: jnp.cos(x[:1]), lambda x: x[:1] * jnp.sin(x[1:2])), dim=1)
TWO = mascot.FunctionRegressor(
    (
        lambda x: jnp.stack([jnp.sin(x[0]), x[0] ** 2]),
        lambda x: jnp.stack([x[0] * x[1], jnp.cos(x[1])]),
    ),
    dim=2,
)
FORMS = {
    "example2": (
        EX2,
        1,
        lambda x1: [np.cos(x1)],
        lambda x1: [-np.sin(x1)],
        lambda x1, x2: [x1 * np.sin(x2)],
    ),
    "p2": (
        TWO,
        2,
        lambda x1: [np.sin(x1), x1**2],
        lambda x1: [np.cos(x1), 2 * x1],
        lambda x1, x2: [x1 * x2, np.cos(x2)],
    ),
}


@pytest.mark.parametrize("seed", range(5))
@pytest.mark.parametrize("is_root", [False, True])
@pytest.mark.parametrize("case", sorted(FORMS))
def test_m2_baseline_matches_closed_form(seed, is_root, case):
    reg, p, phi1, dphi1, phi2 = FORMS[case]
    rng = np.random.default_rng(500 + seed)
    st = random_state(rng, 2, p)
    if is_root:
        st["xi"] = np.array([st["xi"][0], 0.0])
    c, mu, rho = rng.uniform(0.5, 5, 2), rng.uniform(0.1, 1, 2), rng.uniform(0.5, 2, 2)
    lam, gamma = [1.0, 2.0], float(rng.uniform(0.2, 1.0))
    # gains of either sign and of sizes far from 1
    g = rng.choice([-1.0, 1.0], 2) * rng.uniform(0.3, 3.0, 2)
    design = mascot.BacksteppingDesign(c, mu, rho, controller="known_gains")
    kw = dict(c=c, mu=mu, rho=rho, lam=lam, gamma=gamma, is_root=is_root)
    got = baseline_control(design, reg, st, g=g, **kw)
    ref = closed_form_baseline_m2(st, g=g, phi1=phi1, dphi1=dphi1, phi2=phi2, **kw)
    close(got.z, ref["z"])
    close(got.alpha, ref["alpha"])
    close(got.u, ref["u"])
    close(got.zeta_dot, ref["zeta_dot"])
    close(got.theta_hat_dot[0], ref["theta_hat_dot"][0])
    close(got.theta_hat_dot[1], ref["theta_hat_dot"][1])
    close(got.xi_dot, ref["xi_dot"])
    assert got.k_dot.shape == (0,)


@pytest.mark.parametrize("seed", range(4))
@pytest.mark.parametrize("is_root", [False, True])
def test_example1_baseline_divides_the_bracket_of_u_by_g2(seed, is_root):
    """With Example 1's known first step the baseline's `u` is the paper's bracket
    `c_2 z_2 + theta_hat^T phi_2 + Delta_2 - alpha'` (`oracles.known_gain_m2`, whose value
    does not involve `k`) divided by `-g_2`; step 1 and the adaptive laws are the paper's."""
    rng = np.random.default_rng(600 + seed)
    st = random_state(rng, 2, 2, known=1)
    if is_root:
        st["xi"] = np.array([st["xi"][0], 0.0])
    c, mu, rho, lam = [4.0, 3.0], [0.2, 0.3], 2.0, [1.0, 2.0]
    vessel = mascot.norrbin_vessel(1 + seed)
    g = np.asarray(vessel.gains)
    design = mascot.BacksteppingDesign(c, mu, rho, known_gains=[1.0], controller="known_gains")
    kw = dict(c=c, mu=mu, rho=rho, lam=lam, gamma=0.5, is_root=is_root)
    got = baseline_control(design, vessel.regressor, st, g=g, **kw)
    ref = oracles.known_gain_m2(
        st["x"],
        st["xi"],
        0.0,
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
    close(got.u, -ref["v"] / g[1])
    close(got.alpha[0], ref["alpha1"])
    close(got.z, ref["z"])
    close(got.theta_hat_dot[0], ref["theta_hat_dot"])
    close(got.zeta_dot, ref["zeta_dot"])
    close(got.xi_dot, ref["xi_dot"])
    assert got.k_dot.shape == (0,)


def sympy_baseline(m: int, phi: list, *, is_root: bool):
    """The baseline for order `m`, `p = 1`, no known-gain steps, derived with SymPy from the
    formulas of docs/algorithm.md: a function of the named inputs, the constants and `g`,
    returning `z`, `alpha` (`u = alpha[-1]`), `zeta_dot` and `theta_hat_dot`."""
    x = sp.symbols(f"x1:{m + 1}")
    xi = sp.symbols(f"xi1:{m + 1}")
    zeta = sp.symbols(f"zeta1:{m + 1}")
    th = [sp.symbols(f"th{l}_1:{l + 1}") for l in range(1, m + 1)]  # l - 1 + p entries
    c, mu, rho, lam, g = (sp.symbols(f"{n}1:{m + 1}") for n in ("c", "mu", "rho", "lam", "g"))
    t, s, gamma = sp.symbols("t s gamma")
    phis = [sp.sympify(f).subs(dict(zip(oracles.x_symbols(m), x, strict=True))) for f in phi]
    E = sp.exp(RATE * t)
    top = gamma * s - sum(lam[p] * xi[p] for p in range(m))
    xid = [sp.Integer(0)] * m if is_root else [*xi[1:], top]
    z, alpha, zeta_dot, th_dot = [], [], [], []
    for l in range(m):
        if l == 0:
            zl, varpi, phibar, eta = x[0] - xi[0], xid[0], [phis[0]], sp.Integer(1)
        else:
            a = alpha[-1]
            ax = [sp.diff(a, x[q]) for q in range(l)]
            varpi = sp.diff(a, t) + sum(sp.diff(a, xi[p]) * xid[p] for p in range(m))
            for q in range(l):
                varpi += sp.diff(a, zeta[q]) * zeta_dot[q]
                varpi += sum(sp.diff(a, th[q][j]) * th_dot[q][j] for j in range(len(th[q])))
            phibar = [ax[q] * x[q + 1] for q in range(l)]
            phibar.append(phis[l] - sum(ax[q] * phis[q] for q in range(l)))
            eta = sp.sqrt(1 + sum(d**2 for d in ax))
            zl = x[l] - a
        robust = sp.tanh(eta * zl * E)
        v = c[l] * zl + sum(a * b for a, b in zip(th[l], phibar, strict=True))
        v += zeta[l] * eta * robust - varpi
        z.append(zl)
        alpha.append(-v / g[l])
        zeta_dot.append(mu[l] * eta * zl * robust)
        th_dot.append([rho[l] * b * zl for b in phibar])
    args = (x, xi, zeta, *th, t, s, c, mu, rho, lam, gamma, g)
    fn = sp.lambdify(args, [z, alpha, zeta_dot, th_dot], modules="math", cse=True)

    def evaluate(st, c, mu, rho, lam, gamma, g):
        out = fn(st["x"], st["xi"], st["zeta"], *st["theta_hat"], st["t"], st["s"], c, mu, rho,
                 lam, gamma, g)  # fmt: skip
        return dict(zip(("z", "alpha", "zeta_dot", "theta_hat_dot"), out, strict=True))

    return evaluate


X3 = oracles.x_symbols(3)
M3_PHI = [sp.cos(X3[0]), X3[0] * sp.sin(X3[1]), X3[1] * sp.cos(X3[2])]
M3_REG = mascot.FunctionRegressor(
    (
        lambda x: jnp.cos(x[:1]),
        lambda x: x[:1] * jnp.sin(x[1:2]),
        lambda x: x[1:2] * jnp.cos(x[2:3]),
    ),
    dim=1,
)


@pytest.mark.parametrize("m", [1, 2, 3])
@pytest.mark.parametrize("is_root", [False, True])
def test_baseline_matches_sympy(m, is_root):
    reg = mascot.FunctionRegressor(M3_REG.functions[:m], dim=1) if m < 3 else M3_REG
    ref_fn = sympy_baseline(m, M3_PHI[:m], is_root=is_root)
    rng = np.random.default_rng(40 + 2 * m + is_root)
    for _ in range(3):
        st = random_state(rng, m, 1, scale=0.7)
        if is_root:
            st["xi"] = np.concatenate([st["xi"][:1], np.zeros(m - 1)])
        c, mu, rho = rng.uniform(0.5, 3, m), rng.uniform(0.1, 1, m), rng.uniform(0.5, 2, m)
        g = rng.choice([-1.0, 1.0], m) * rng.uniform(0.3, 3.0, m)
        lam = mascot.binomial_lambda(m)
        kw = dict(c=c, mu=mu, rho=rho, lam=lam, gamma=0.7)
        design = mascot.BacksteppingDesign(c, mu, rho, controller="known_gains")
        got = baseline_control(design, reg, st, g=g, is_root=is_root, **kw)
        ref = ref_fn(st, g=g, **kw)
        close(got.z, ref["z"], 1e-8)
        close(got.alpha, ref["alpha"], 1e-8)
        close(got.zeta_dot, ref["zeta_dot"], 1e-8)
        for a, b in zip(got.theta_hat_dot, ref["theta_hat_dot"], strict=True):
            close(a, b, 1e-8)


# -- (2) the state layout -----------------------------------------------------------------------


@pytest.mark.parametrize(
    ("m", "p", "known"), [(1, 1, 0), (2, 1, 0), (2, 2, 1), (3, 2, 0), (3, 1, 2)]
)
def test_baseline_layout_has_no_k(m, p, known):
    design = mascot.BacksteppingDesign(
        1.0, 1.0, 1.0, known_gains=[1.0] * known, controller="known_gains"
    )
    lay = design.layout(m, p)
    assert not lay.nussbaum and list(lay.k_steps) == []
    assert lay.k.stop - lay.k.start == 0
    unknown = range(known + 1, m + 1)
    names = [f"x_{l}" for l in range(1, m + 1)] + [f"xi_{l}" for l in range(1, m + 1)]
    names += [f"zeta_{l}" for l in range(1, m + 1)]
    for l in unknown:
        names += [f"theta_hat_{l}[{j}]" for j in range(1, l - known + p)]
    assert lay.names() == names
    assert lay.size == len(names) == 3 * m + sum(l - 1 - known + p for l in unknown)
    # the slices tile the state in order, and name what the names say
    parts = [lay.x, lay.xi, lay.k, lay.zeta] + [lay.theta(l) for l in unknown]
    assert parts[0].start == 0 and parts[-1].stop == lay.size
    assert all(a.stop == b.start for a, b in zip(parts, parts[1:], strict=False))
    got = np.asarray(lay.names())
    assert list(got[lay.zeta]) == [f"zeta_{l}" for l in range(1, m + 1)]
    for l in unknown:
        assert all(n.startswith(f"theta_hat_{l}[") for n in got[lay.theta(l)])


@pytest.mark.parametrize(("m", "p", "known"), [(1, 1, 0), (2, 1, 0), (2, 2, 1), (3, 1, 2)])
def test_nussbaum_layout_is_unchanged(m, p, known):
    """The paper's layout: `k` after `xi`, one entry per adaptive step, then `zeta` and the
    estimates, at the offsets `2m`, `3m - r`, `4m - r`."""
    design = mascot.BacksteppingDesign(1.0, 1.0, 1.0, known_gains=[1.0] * known)
    lay = design.layout(m, p)
    assert lay == StateLayout(m=m, p=p, known=known) and lay.nussbaum
    assert list(lay.k_steps) == list(range(known + 1, m + 1))
    assert lay.k == slice(2 * m, 3 * m - known)
    assert lay.zeta == slice(3 * m - known, 4 * m - known)
    assert lay.theta(known + 1).start == 4 * m - known
    assert [n for n in lay.names() if n.startswith("k_")] == [
        f"k_{l}" for l in range(known + 1, m + 1)
    ]


# -- (3) the paper's controller is unchanged -------------------------------------------------------

# u of the paper's controller at the states below, as the code gave them before the baseline
# existed (float.hex, computed with this suite's `random_state` and constants).
BEFORE = {
    "general": ["-0x1.286892df8b33dp+2", "0x1.5c43cef27a4c3p+3", "0x1.5fcdfa1cea005p+1"],
    "known": ["-0x1.6dfa0cfd58cedp-1", "0x1.28c8cf2351824p+1", "-0x1.2034751f996d5p+0"],
}


def _paper_inputs(case: str, seed: int):
    rng = np.random.default_rng(900 + seed)
    if case == "general":
        st = random_state(rng, 2, 1)
        design = mascot.BacksteppingDesign([5.0, 4.0], [0.5, 0.3], [1.0, 2.0])
        return st, design, EX2, dict(c=[5.0, 4.0], mu=[0.5, 0.3], rho=[1.0, 2.0])
    st = random_state(rng, 2, 2, known=1)
    design = mascot.BacksteppingDesign(4.0, 0.2, 2.0, known_gains=[1.0])
    return st, design, mascot.norrbin_vessel(1).regressor, dict(c=4.0, mu=0.2, rho=2.0)


def _paper_u(design, reg, st, const):
    lay = design.layout(reg.order, reg.dim)
    w = pack_state(lay, st["x"], st["xi"], st["k"], st["zeta"], st["theta_hat"])
    return control(design, lay, reg, const, w, jnp.asarray(st["t"]), jnp.asarray(st["s"]))


@pytest.mark.parametrize("seed", range(3))
@pytest.mark.parametrize("case", ["general", "known"])
def test_the_paper_controller_is_unchanged(case, seed):
    st, design, reg, kw = _paper_inputs(case, seed)
    explicit = mascot.BacksteppingDesign(
        kw["c"], kw["mu"], kw["rho"], known_gains=design.known_gains, controller="nussbaum"
    )
    assert explicit == design and design.controller == "nussbaum"
    const = constants(2, lam=[1.0, 2.0], gamma=0.6, is_root=False, **kw)
    got = _paper_u(design, reg, st, const)
    # the gains handed to the constants are not read by the paper's controller
    with_g = constants(2, lam=[1.0, 2.0], gamma=0.6, is_root=False, g=[-3.0, 7.0], **kw)
    again = _paper_u(design, reg, st, with_g)
    assert float(again.u) == float(got.u)
    np.testing.assert_array_equal(np.asarray(again.k_dot), np.asarray(got.k_dot))
    # the values of before, and the independent closed forms
    close(got.u, float.fromhex(BEFORE[case][seed]), 1e-13)
    if case == "general":
        ref = oracles.closed_form_m2(
            st["x"], st["xi"], st["k"], st["theta_hat"], st["zeta"], st["t"], st["s"],
            kw["c"], kw["mu"], kw["rho"], [1.0, 2.0], 0.6, False,
            lambda x1: [np.cos(x1)], lambda x1: [-np.sin(x1)], lambda x1, x2: [x1 * np.sin(x2)],
        )  # fmt: skip
    else:
        ref = oracles.known_gain_m2(
            st["x"], st["xi"], float(st["k"][0]), st["theta_hat"][0], st["zeta"], st["t"],
            st["s"], [4.0, 4.0], [0.2, 0.2], 2.0, [1.0, 2.0], 0.6, False, oracles.example1_phi2,
        )  # fmt: skip
    close(got.u, ref["u"])


def test_only_the_baseline_is_handed_the_gains():
    """The closed loop gives the agents' gains to the baseline's controller only; the paper's
    never sees them, and a baseline `u` of order 2 scales with `1/g_2` (`v_2` does not involve
    `g_2`)."""
    reg = EX2
    agents = [
        mascot.Agent(reg, gains=[1.1 - 0.1 * i, (-1) ** i * 0.7], theta=[0.5]) for i in (1, 2)
    ]
    scaled = [mascot.Agent(reg, gains=[a.gains[0], 4.0 * a.gains[1]], theta=[0.5]) for a in agents]
    topo = mascot.Topology.ring(2)
    ref = mascot.ReferenceGenerator([1.0, 2.0])
    x = np.array([[0.3, -0.2], [-0.5, 0.4]])

    def u_of(design, group):
        net = mascot.Network(topo, group, design, ref)
        closed = ClosedLoop(net, net.gammas(x[:, 0]))
        (g,) = closed.groups
        lay = g.layout
        w = np.zeros((2, lay.size))
        w[:, lay.x], w[:, lay.xi] = x, x + 0.1
        w[:, lay.k], w[:, lay.zeta] = 0.7, 0.2  # (no k in the baseline's layout)
        for l in lay.unknown_steps:
            w[:, lay.theta(l)] = 0.3
        (sig,) = closed.signals(jnp.asarray(1.0), (jnp.asarray(w),))
        return g.const.g, np.asarray(sig.u)

    paper = mascot.BacksteppingDesign(5.0, 0.5, 1.0)
    base = mascot.BacksteppingDesign(5.0, 0.5, 1.0, controller="known_gains")
    g_paper, u_paper = u_of(paper, agents)
    assert g_paper is None and np.all(u_paper != 0)
    np.testing.assert_array_equal(u_of(paper, scaled)[1], u_paper)
    g_base, u_base = u_of(base, agents)
    np.testing.assert_array_equal(
        np.asarray(g_base), np.stack([np.asarray(a.gains) for a in agents])
    )
    close(u_of(base, scaled)[1], u_base / 4.0, 1e-13)


def test_design_reads_and_writes_the_controller():
    d = mascot.BacksteppingDesign.from_dict({"c": [5.0], "controller": "known_gains"}, m=2)
    assert d.controller == "known_gains" and not d.uses_nussbaum
    assert d.to_dict()["controller"] == "known_gains"
    assert mascot.BacksteppingDesign.from_dict(d.to_dict(), m=2) == d
    assert mascot.BacksteppingDesign().to_dict()["controller"] == "nussbaum"
    assert mascot.BacksteppingDesign.from_dict({}).controller == "nussbaum"
    with pytest.raises(
        mascot.DesignError, match=r"^controller must be one of nussbaum, known_gains, got 'pid'$"
    ):
        mascot.BacksteppingDesign(controller="pid")
    for bad, shown in (("pid", "'pid'"), (1, "1"), (["known_gains"], "['known_gains']")):
        with pytest.raises(mascot.DesignError) as info:
            mascot.BacksteppingDesign.from_dict({"controller": bad})
        assert str(info.value) == f"controller: is {shown}; one of nussbaum, known_gains"


# -- (4) a run ----------------------------------------------------------------------------------


def test_example2_baseline_reaches_consensus():
    sc = scenario_from_dict(scenario_document("example2_baseline", t1=6.0), source="baseline")
    assert sc.network.design.controller == "known_gains"
    r = sc.simulate()
    assert r.complete and np.all(np.isfinite(r.x))
    assert r.spread[0] == pytest.approx(2 * np.pi)
    # the outputs draw together with their references, and track them
    assert r.spread[-1] < r.spread[0] / 6
    ds = r.to_xarray()
    late = ds["time"].values >= 5.0
    assert np.abs(ds["z"].values[late, :, 0]).max() < 0.2
    assert np.all(np.isnan(ds["k"].values)) and np.all(np.isnan(ds["nussbaum"].values))


# -- (5) scenario files ---------------------------------------------------------------------------

BAD = {
    "controller_unknown": "design.controller: is 'pid'; one of nussbaum, known_gains",
    "controller_not_string": "design.controller: is 1; one of nussbaum, known_gains",
}


@pytest.mark.parametrize("name", sorted(BAD))
def test_loader_refuses_a_bad_controller(name):
    path = BAD_SCENARIOS / f"{name}.toml"
    with pytest.raises(mascot.ScenarioError) as info:
        load_scenario(path)
    assert str(info.value) == f"{path}: {BAD[name]}"


@pytest.mark.parametrize("name", sorted(BAD))
@pytest.mark.parametrize("command", ["run", "check"])
def test_cli_refuses_a_bad_controller_with_one_line(name, command, tmp_path, capsys):
    out = tmp_path / "out"
    argv = [command, BAD_SCENARIOS / f"{name}.toml"] + (["--out", out] if command == "run" else [])
    code, stdout, stderr = run_cli(argv, capsys)
    assert code == 2
    lines = stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("mascot: error: "), stderr
    assert BAD[name] in lines[0]
    assert "Traceback" not in stderr + stdout and stdout == ""
    assert not out.exists()


@pytest.mark.parametrize(
    ("name", "paper"), [("example1_baseline", "example1_s1"), ("example2_baseline", "example2")]
)
def test_the_baseline_files_are_their_papers_case_with_the_baseline_controller(name, paper, capsys):
    base, ref = scenario_document(name), scenario_document(paper)
    assert base["name"] == name and "known-gain baseline" in base["description"]
    assert base.pop("design").pop("controller") == "known_gains"
    ref_design = ref.pop("design")
    ref_design.pop("nussbaum")
    for key in ("name", "description"):
        base.pop(key), ref.pop(key)
    assert base == ref
    assert scenario_document(name)["design"] == {**ref_design, "controller": "known_gains"}
    code, stdout, stderr = run_cli(["check", SCENARIOS / f"{name}.toml"], capsys)
    assert code == 0 and stderr == "", stdout + stderr
    assert "result: all assumptions hold" in stdout
