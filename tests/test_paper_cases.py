"""The paper's three simulation cases reach consensus (Theorem 1), with every signal finite."""

import dataclasses
import json

import numpy as np
import pytest

import mascot

# Consensus is a property of the closed loop, not of the integration accuracy: these runs use
# rtol = 1e-6 to fit the suite's time budget. The accuracy of the default tolerances is checked
# on its own in test_default_tolerances_agree_with_100x_tighter.
CONSENSUS_SOLVER = mascot.RosenbrockW(rtol=1e-6, atol=1e-9)


@pytest.fixture(scope="module", params=mascot.PAPER_CASES)
def case(request):
    sc = mascot.paper_scenario(request.param, t1=30.0, seed=0)
    r = mascot.simulate(sc.network, sc.t1, sc.x0, xi0=sc.xi0, ts=sc.ts, solver=CONSENSUS_SOLVER)
    return sc, r


def test_consensus_at_30_s(case):
    sc, r = case
    assert r.complete, r.message
    assert r.ts[0] == 0.0 and r.ts[-1] == pytest.approx(30.0)
    assert r.spread[-1] < r.spread[0] / 100, (r.spread[0], r.spread[-1])
    m = mascot.metrics(r)
    assert isinstance(m, mascot.Metrics)
    assert m.all_finite
    assert m.settling_time is not None and m.settling_time < 30.0
    assert np.all(np.isfinite(r.peak_u)) and np.all(r.peak_u > 0)
    # peaks over accepted steps bound the peaks seen on the (interpolated) output grid, up to
    # the interpolant's overshoot between steps; the reported peaks cover both
    ds = r.to_xarray()
    grid_u = np.nanmax(np.abs(ds["u"].values), axis=0)
    grid_x = np.nanmax(np.abs(ds["x"].values), axis=0)
    assert np.all(r.peak_u >= grid_u * (1 - 1e-3))
    assert np.all(r.peak_x >= grid_x * (1 - 1e-3))
    assert np.all(np.asarray(m.peak_abs_u) >= np.maximum(r.peak_u, grid_u))
    assert np.all(np.asarray(m.peak_abs_x) >= np.maximum(r.peak_x, grid_x))


def test_s2_converges_towards_the_roots_gamma(case):
    sc, r = case
    if sc.name != "example1_s2":
        pytest.skip("only S2 has a root")
    gamma1 = sc.draws["root_gamma"]
    assert -np.pi / 2 <= gamma1 <= np.pi / 2
    assert r.gammas[0] == gamma1
    # xi_1 of the root is the constant gamma_1; every course approaches it
    ds = r.to_xarray()
    np.testing.assert_allclose(ds["xi"].sel(agent=1, step=1).values, gamma1, rtol=1e-14)
    dist0 = np.abs(r.y[0] - gamma1)
    dist = np.abs(r.y[-1] - gamma1)
    assert np.all(dist < 0.02), dist
    assert np.max(dist) < np.max(dist0) / 50
    m = mascot.metrics(r, dataset=ds)
    assert m.case == "C2" and m.root == 1 and m.gamma_root == gamma1 == m.gamma_i[0]
    np.testing.assert_array_equal(m.final_distance_to_gamma_root, dist)
    d = m.to_dict()
    assert list(d) == [f.name for f in dataclasses.fields(mascot.Metrics)]
    assert d["final_spread"] == m.final_spread == r.spread[-1]
    json.dumps(d, allow_nan=False)  # JSON types only


def test_example1_vessels_have_mixed_gain_signs():
    gains = [mascot.norrbin_vessel(i).gains[1] for i in range(1, 6)]
    assert sorted(np.sign(gains).tolist()) == [-1, -1, -1, 1, 1]  # T_i < 0 for odd i


def test_default_tolerances_agree_with_100x_tighter():
    # Example 2's transient (the Nussbaum search, t < 5 s) is where errors are made; 10 s
    # covers it.
    sc = mascot.paper_scenario("example2", t1=10.0)
    solver = sc.solver
    assert isinstance(solver, mascot.AutoSwitch)  # the default: explicit transient, then implicit
    tight = mascot.RosenbrockW(
        rtol=solver.rtol / 100,
        atol=solver.atol / 100,
        max_steps=4 * solver.max_steps,
        tableau=solver.implicit.tableau,
    )
    a = sc.simulate()
    b = mascot.simulate(sc.network, sc.t1, sc.x0, xi0=sc.xi0, ts=sc.ts, solver=tight)
    # stiff at t = 1.05, back to the explicit pair for the second fast transient (t = 1.1, where
    # the Rosenbrock method needs steps of 5e-5), stiff again from t = 1.45
    assert a.stats["explicit_steps"] > 0 and a.stats["switches"] >= 3
    err = np.max(np.abs(a.x - b.x))
    assert err < 1e-5, err
