"""The explicit/implicit switching solver: the Dormand-Prince tableau against the order
conditions, runs that switch (forced back and forth, or by the stiffness test) against tight
Rosenbrock runs, validation, and the ensemble's use of the implicit method alone."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import sine_ring_network as ring_network

import mascot
from mascot._errors import MascotError
from mascot._solver import _explicit

ROSENBROCK = mascot.RosenbrockW(rtol=1e-7, atol=1e-10)
TIGHT = mascot.RosenbrockW(rtol=1e-11, atol=1e-13)
X0 = np.array([[0.5], [-0.5], [1.0]])
TS = np.linspace(0.0, 4.0, 41)


# -- the tableau ---------------------------------------------------------------------------


def order_conditions(a, b, c):
    """``sum b Phi(tree) - 1/gamma(tree)`` for the 17 rooted trees of order <= 5, by order."""
    ac, ac2, ac3 = a @ c, a @ c**2, a @ c**3
    aac = a @ ac
    return {
        1: [b.sum() - 1],
        2: [b @ c - 1 / 2],
        3: [b @ c**2 - 1 / 3, b @ ac - 1 / 6],
        4: [b @ c**3 - 1 / 4, b @ (c * ac) - 1 / 8, b @ ac2 - 1 / 12, b @ aac - 1 / 24],
        5: [
            b @ c**4 - 1 / 5,
            b @ (c**2 * ac) - 1 / 10,
            b @ ac**2 - 1 / 20,
            b @ (c * ac2) - 1 / 15,
            b @ (c * aac) - 1 / 30,
            b @ ac3 - 1 / 20,
            b @ (a @ (c * ac)) - 1 / 40,
            b @ (a @ ac2) - 1 / 60,
            b @ (a @ aac) - 1 / 120,
        ],
    }


def test_dormand_prince_orders():
    a, b, bhat, c = _explicit.butcher()
    np.testing.assert_allclose(a.sum(axis=1), c, atol=1e-15)  # row sums are the nodes
    np.testing.assert_array_equal(a[6, :6], b[:6])  # first same as last: stage 7 is y_new
    assert np.all(np.triu(a) == 0)
    for order, conds in order_conditions(a, b, c).items():
        np.testing.assert_allclose(conds, 0, atol=1e-14, err_msg=f"b, order {order}")
    embedded = order_conditions(a, bhat, c)
    for order in (1, 2, 3, 4):
        np.testing.assert_allclose(embedded[order], 0, atol=1e-14, err_msg=f"bhat, {order}")
    # the embedded solution is of order 4 exactly, so the error estimate is not zero
    assert np.max(np.abs(embedded[5])) > 1e-4


# -- runs ------------------------------------------------------------------------------------


def test_forced_switching_back_and_forth_matches_a_tight_run():
    # thresholds that switch after every 3 steps in either direction: each handover (the
    # Jacobian taken up, the field carried over, the output filled) must be seamless
    ping_pong = mascot.AutoSwitch(
        stiff=ROSENBROCK,
        stiff_threshold=1e-12,
        stiff_after=3,
        nonstiff_threshold=1e12,
        nonstiff_after=3,
    )
    net = ring_network()
    r = mascot.simulate(net, 4.0, X0, ts=TS, solver=ping_pong)
    ref = mascot.simulate(net, 4.0, X0, ts=TS, solver=TIGHT)
    assert r.stats["switches"] >= 20
    assert 0 < r.stats["explicit_steps"] < r.stats["steps"]
    np.testing.assert_allclose(r.x, ref.x, rtol=0, atol=1e-5)  # RosenbrockW alone: 4.4e-6
    # peaks are sampled at the accepted steps, which differ between the runs
    np.testing.assert_allclose(r.peak_u, ref.peak_u, rtol=3e-3)


def test_explicit_throughout_matches_a_tight_run():
    # the ring network is not stiff at these tolerances: no switch, explicit steps only
    auto = mascot.AutoSwitch(stiff=ROSENBROCK)
    net = ring_network()
    r = mascot.simulate(net, 4.0, X0, ts=TS, solver=auto)
    ref = mascot.simulate(net, 4.0, X0, ts=TS, solver=TIGHT)
    assert r.stats["switches"] == 0 and r.stats["explicit_steps"] == r.stats["steps"]
    assert r.stats["jacobian_evaluations"] == 1  # the starting point only
    np.testing.assert_allclose(r.x, ref.x, rtol=0, atol=1e-5)  # RosenbrockW alone: 4.4e-6
    # peaks are sampled at the accepted steps, which differ between the runs
    np.testing.assert_allclose(r.peak_u, ref.peak_u, rtol=3e-3)


def test_example1_transient_explicit_then_stiff():
    # Example 1: the Nussbaum search (t < 0.35 s) is accuracy-limited, then the robust terms
    # make the loop stiff (|lambda| about 5e3); the stiffness test hands over once, at t of
    # about 1 s
    sc = mascot.paper_scenario("example1_s1", t1=2.0)
    assert isinstance(sc.solver, mascot.AutoSwitch)
    r = sc.simulate()
    assert r.stats["switches"] == 1
    assert r.stats["explicit_steps"] > 0.9 * r.stats["steps"]
    tight = mascot.RosenbrockW(rtol=3e-11, atol=1e-12, max_steps=10**7)
    ref = mascot.simulate(sc.network, 2.0, sc.x0, xi0=sc.xi0, ts=sc.ts, solver=tight)
    # RosenbrockW at the default tolerances is 3.9e-7 off in x_1 over 30 s
    np.testing.assert_allclose(r.x[..., 0], ref.x[..., 0], rtol=0, atol=1e-7)
    np.testing.assert_allclose(r.x, ref.x, rtol=1e-6, atol=1e-7)


@pytest.mark.parametrize(
    "kwargs, fragment",
    [
        ({"stiff": "rodas"}, "stiff must be a RosenbrockW, got str"),
        ({"explicit_tolerance": 0.0}, "explicit_tolerance must be > 0, got 0.0"),
        ({"stiff_threshold": float("nan")}, "stiff_threshold must be a finite number"),
        ({"stiff_after": 0}, "stiff_after must be >= 1, got 0"),
        ({"nonstiff_after": 2.5}, "nonstiff_after must be an int, got 2.5"),
    ],
)
def test_bad_settings_are_refused(kwargs, fragment):
    with pytest.raises(MascotError, match=fragment):
        mascot.AutoSwitch(**kwargs)


def test_solver_must_be_a_solver():
    with pytest.raises(MascotError, match="solver must be an AutoSwitch or a RosenbrockW, got"):
        mascot.simulate(ring_network(), 1.0, X0, solver="rodas")


def test_tolerances_and_label_come_from_the_stiff_solver():
    auto = mascot.AutoSwitch(stiff=ROSENBROCK)
    assert (auto.rtol, auto.atol, auto.max_steps) == (1e-7, 1e-10, ROSENBROCK.max_steps)
    assert auto.implicit is ROSENBROCK and ROSENBROCK.implicit is ROSENBROCK
    assert auto.label == "AutoSwitch(DOPRI5, RosenbrockW/RODAS5P)"


def test_ensemble_integrates_with_the_stiff_solver_alone():
    net = ring_network()
    x0 = np.stack([X0, -X0])
    a = mascot.simulate_ensemble(net, 1.0, x0, solver=mascot.AutoSwitch(stiff=ROSENBROCK))
    b = mascot.simulate_ensemble(net, 1.0, x0, solver=ROSENBROCK)
    for ra, rb in zip(a.members, b.members, strict=True):
        assert ra.stats["explicit_steps"] == 0
        assert ra.stats["steps"] == rb.stats["steps"]
        np.testing.assert_array_equal(ra.x, rb.x)


def test_rolled_and_unrolled_stages_agree():
    # from m = 3 on the stages run in a rolled loop; both forms are the same step
    sc = mascot.scenario_from_dict(mascot._cases.third_order_spec(t1=1.0))
    _, _, closed, y0 = mascot._simulate.initial_values(sc.network, sc.x0, xi0=sc.xi0)
    y = tuple(jnp.asarray(a) for a in y0)
    f = closed.rhs(0.1, y)
    rolled = _explicit.attempt(closed, 0.1, y, f, 1e-3, unroll=False)
    unrolled = _explicit.attempt(closed, 0.1, y, f, 1e-3, unroll=True)
    for a, b in zip(jax.tree.leaves(rolled[:4]), jax.tree.leaves(unrolled[:4]), strict=True):
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-12, atol=1e-14)
    # h |lambda| comes from differences of nearly equal stages: rounding shows at 1e-9
    np.testing.assert_allclose(float(rolled[4]), float(unrolled[4]), rtol=1e-6)
    assert float(rolled[4]) > 0
