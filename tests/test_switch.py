"""The explicit/implicit switching solver: the Dormand-Prince tableau against the order
conditions, runs that switch (forced back and forth, or by the stiffness test) against tight
Rosenbrock runs, validation, and the ensemble's use of the implicit method alone."""

import functools
import math
import threading

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import sine_ring_network as ring_network

import mascot
from mascot import _simulate
from mascot._errors import MascotError
from mascot._runtime import _compile
from mascot._simulate import initial_values
from mascot._solver import _driver, _explicit
from mascot._solver._loop import KINDS, compiled_advance
from mascot._solver._rk_tableau import DOP853, DOPRI5
from mascot._solver._state import initial_state, unfinished

ROSENBROCK = mascot.RosenbrockW(rtol=1e-7, atol=1e-10)
TIGHT = mascot.RosenbrockW(rtol=1e-11, atol=1e-13)
X0 = np.array([[0.5], [-0.5], [1.0]])
TS = np.linspace(0.0, 4.0, 41)


# -- the tableaus ------------------------------------------------------------------------


@functools.cache
def rooted_trees(n: int) -> tuple:
    """Every rooted tree with ``n`` nodes, as the sorted tuple of the root's subtrees."""
    if n == 1:
        return ((),)
    found = set()

    def grow(remaining, children):
        if remaining == 0:
            found.add(tuple(sorted(children)))
            return
        for size in range(1, remaining + 1):
            for sub in rooted_trees(size):
                grow(remaining - size, children + [sub])

    grow(n - 1, [])
    return tuple(sorted(found))


def size(tree) -> int:
    return 1 + sum(size(c) for c in tree)


def density(tree) -> int:
    """gamma(tree) = |tree| prod gamma(subtrees)."""
    return size(tree) * math.prod(density(c) for c in tree)


def residuals(a, b, order):
    """``b . Phi(tree) - 1/gamma(tree)`` for every rooted tree with ``order`` nodes (Butcher's
    order conditions: a method has order p when they vanish for all orders <= p)."""

    def phi(tree):
        return math.prod((a @ phi(c) for c in tree), start=np.ones(a.shape[0]))

    return np.array([b @ phi(t) - 1 / density(t) for t in rooted_trees(order)])


def test_the_trees_are_all_there():
    # the number of rooted trees with n nodes (OEIS A000081)
    assert [len(rooted_trees(n)) for n in range(1, 9)] == [1, 1, 2, 4, 9, 20, 48, 115]


def solution_order(a, b, atol, upto):
    """The largest p <= upto with every condition of order <= p met to ``atol``."""
    for p in range(1, upto + 1):
        if np.max(np.abs(residuals(a, b, p))) > atol:
            return p - 1
    return upto


@pytest.mark.parametrize(
    "tab, orders, atol",
    [
        # (solution, embedded estimates): DOPRI5 5 and 4; DOP853 8, then 5 and 3
        (DOPRI5, (5, 4), 1e-14),
        (DOP853, (8, 5, 3), 1e-12),
    ],
    ids=lambda v: getattr(v, "name", None),
)
def test_explicit_pairs_have_their_orders(tab, orders, atol):
    assert not np.any(np.triu(tab.a)) and tab.c[-1] == pytest.approx(1.0, abs=1e-15)
    a_ext, c_ext = tab.extended()
    np.testing.assert_allclose(a_ext.sum(axis=1), c_ext, atol=1e-15)
    b_ext = a_ext[-1]  # the solution: the last row of the extended tableau
    assert solution_order(a_ext, b_ext, atol, orders[0]) == orders[0]
    assert tab.order == orders[0]
    # an estimate e = b - bhat: bhat has exactly the stated order, so e does not vanish
    estimates = [tab.e] if tab.e_low is None else [tab.e, tab.e_low]
    for e, order in zip(estimates, orders[1:], strict=True):
        bhat = b_ext - e
        assert solution_order(a_ext, bhat, atol, order + 1) == order
    # DOP853's norm e5^2 / sqrt(e5^2 + 0.01 e3^2) is O(h^8): the controller takes it as order 7
    assert tab.error_order == (orders[1] if tab.e_low is None else 7)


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
    # peaks are sampled at the accepted steps, which differ between the runs (DOP853's steps
    # are long: 3.7e-3 here)
    np.testing.assert_allclose(r.peak_u, ref.peak_u, rtol=6e-3)


def test_the_two_loops_take_the_steps_of_the_combined_loop():
    """A switching run as two compiled loops, one per kind of step, each ending at a switch
    (what ``simulate`` runs), against one loop that takes both kinds: the same steps, and the
    same solution to rounding (the explicit loop evaluates the field without the Jacobian, so
    the field after a switch comes from another compiled expression)."""
    ping_pong = mascot.AutoSwitch(
        stiff=ROSENBROCK, stiff_threshold=1e-12, stiff_after=3, nonstiff_after=3,
        nonstiff_threshold=1e12,
    )  # fmt: skip
    net = ring_network()
    _, _, closed, y0 = initial_values(net, X0)
    t_end = jnp.asarray(4.0)
    start = initial_state(
        closed.layouts, 0.0, tuple(jnp.asarray(a) for a in y0), jnp.asarray(TS), stiff=False
    )
    combined = compiled_advance(closed, ping_pong, start, t_end)
    state, calls = start, []
    while bool(unfinished(state, t_end)):
        calls.append(KINDS[int(state.stiff)])
        state = compiled_advance(closed, ping_pong, state, t_end, None, calls[-1])
    assert int(state.switches) == int(combined.switches) >= 20
    assert len(calls) == int(state.switches) + 1 and calls[:2] == ["explicit", "implicit"]
    for key in ("steps", "explicit_steps", "rhs_evals"):
        assert int(getattr(state, key)) == int(getattr(combined, key)), key
    # a Jacobian for each switch to implicit steps, none at an explicit step's point
    assert int(state.jac_evals) < int(combined.jac_evals)
    np.testing.assert_allclose(state.saved[0], combined.saved[0], rtol=0, atol=1e-10)
    with pytest.raises(ValueError, match="kind must be"):
        compiled_advance(closed, ping_pong, start, t_end, None, "both")


def test_a_failure_compiling_the_second_loop_reaches_the_caller(monkeypatch):
    """The loop of the other kind compiles on a thread; what it raises is raised by
    ``simulate`` in the caller's thread, and the run does not hang waiting for it."""
    real = _driver.compiled_advance

    def failing(closed, solver, state, t_end, step_limit=None, kind=None):
        if kind == "implicit":
            raise RuntimeError("compilation of the implicit loop failed")
        return real(closed, solver, state, t_end, step_limit, kind)

    monkeypatch.setattr(_driver, "compiled_advance", failing)
    with pytest.raises(RuntimeError, match="implicit loop failed"):
        mascot.simulate(ring_network(), 1.0, X0, solver=mascot.AutoSwitch(stiff=ROSENBROCK))
    assert _compile._waiting == []


def test_simulate_leaves_no_thread_running_and_warms_the_signals_once(monkeypatch):
    """The second loop's compilation and the dataset's signals compile on threads during a
    run; both are done when ``simulate`` returns, and a second run of the same structure and
    shapes does not warm the signals again. (The signals are warmed once the run's loops are
    compiled: a one-kind solver makes that the first round, whatever the timing.)"""
    started = []
    real = _simulate.warm_signals

    def counting(*args):
        warmup = real(*args)
        started.append(warmup is not None)
        return warmup

    monkeypatch.setattr(_simulate, "warm_signals", counting)
    ts = np.linspace(0.0, 1.0, 17)  # a grid of its own: no other test warmed these shapes
    net = ring_network()
    mascot.simulate(net, 1.0, X0, ts=ts, solver=mascot.AutoSwitch(stiff=ROSENBROCK))
    assert not [t.name for t in threading.enumerate() if t.name.startswith("mascot-compile")]
    started.clear()
    ts = np.linspace(0.0, 1.0, 19)
    first = mascot.simulate(net, 1.0, X0, ts=ts, solver=ROSENBROCK)
    assert not [t.name for t in threading.enumerate() if t.name.startswith("mascot-compile")]
    second = mascot.simulate(net, 1.0, X0 * 0.5, ts=ts, solver=ROSENBROCK)
    assert started == [True, False]
    assert first.to_xarray()["u"].shape == second.to_xarray()["u"].shape == (19, 3)


@pytest.mark.parametrize(
    "unroll, order",
    [
        (None, ["MainThread", "mascot-compile-implicit"]),
        (False, ["mascot-compile-implicit", "MainThread"]),
    ],
    ids=["unrolled-explicit-first", "rolled-implicit-first"],
)
def test_the_loop_with_the_longer_compilation_is_traced_first(unroll, order):
    """Tracing holds the interpreter lock: a switching run traces its two loops one after the
    other, the larger program first, and the second once the first one's backend compilation
    has begun. With its stages unrolled (up to m = 2) the explicit loop, which the run starts
    with, is the larger; rolled, the implicit loop on the thread."""
    traced = []

    def listener(event, duration, **kwargs):
        if event.endswith("jaxpr_trace_duration") and kwargs.get("fun_name") == "advance":
            traced.append(threading.current_thread().name)

    jax.monitoring.register_event_duration_secs_listener(listener)
    try:
        # shapes of their own: both loops are traced anew
        ts = np.linspace(0.0, 0.5, 23 if unroll is None else 25)
        solver = mascot.AutoSwitch(stiff=ROSENBROCK, unroll=unroll)
        mascot.simulate(ring_network(), 0.5, X0, ts=ts, solver=solver)
    finally:
        jax.monitoring.unregister_event_duration_listener(listener)
    assert traced == order


@pytest.mark.parametrize(
    "kwargs",
    # DOP853's steps on the ring reach its default threshold (h |lambda| = 3.66) after about
    # 110 steps; 5 keeps it explicit
    [{"explicit": "DOPRI5"}, {"explicit": "DOP853", "stiff_threshold": 5.0}],
    ids=["DOPRI5", "DOP853"],
)
def test_explicit_throughout_matches_a_tight_run(kwargs):
    # the ring network is not stiff at these tolerances: no switch, explicit steps only
    auto = mascot.AutoSwitch(stiff=ROSENBROCK, **kwargs)
    net = ring_network()
    r = mascot.simulate(net, 4.0, X0, ts=TS, solver=auto)
    ref = mascot.simulate(net, 4.0, X0, ts=TS, solver=TIGHT)
    assert r.stats["switches"] == 0 and r.stats["explicit_steps"] == r.stats["steps"]
    assert r.stats["jacobian_evaluations"] == 0  # the explicit loop evaluates the field alone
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
        ({"explicit": "RK45"}, "explicit must be one of 'DOPRI5', 'DOP853', got 'RK45'"),
        ({"unroll": "yes"}, "unroll must be True, False or None, got 'yes'"),
        ({"nonstiff_after": 2.5}, "nonstiff_after must be an int, got 2.5"),
    ],
)
def test_bad_settings_are_refused(kwargs, fragment):
    with pytest.raises(MascotError, match=fragment):
        mascot.AutoSwitch(**kwargs)


def test_solver_must_be_a_solver():
    with pytest.raises(
        MascotError, match="solver must be an AutoSwitch, a RosenbrockW or a Multirate, got"
    ):
        mascot.simulate(ring_network(), 1.0, X0, solver="rodas")


def test_tolerances_and_label_come_from_the_stiff_solver():
    auto = mascot.AutoSwitch(stiff=ROSENBROCK)
    assert (auto.rtol, auto.atol, auto.max_steps) == (1e-7, 1e-10, ROSENBROCK.max_steps)
    assert auto.implicit is ROSENBROCK and ROSENBROCK.implicit is ROSENBROCK
    assert auto.label == "AutoSwitch(DOP853, RosenbrockW/RODAS5P)"
    assert mascot.AutoSwitch(explicit="DOPRI5").label.startswith("AutoSwitch(DOPRI5, ")


def test_ensemble_members_switch_as_their_single_runs_do():
    # an ensemble with AutoSwitch takes both kinds of steps (in batches of one kind each),
    # and every member takes the steps of its single run
    net, auto = ring_network(), mascot.AutoSwitch(stiff=ROSENBROCK)
    x0 = np.stack([X0, -X0])
    ens = mascot.simulate_ensemble(net, 1.0, x0, solver=auto)
    for member, x in zip(ens.members, x0, strict=True):
        single = mascot.simulate(net, 1.0, x, solver=auto)
        assert member.stats["explicit_steps"] == single.stats["explicit_steps"] > 0
        assert member.stats["steps"] == single.stats["steps"]
        np.testing.assert_allclose(member.x, single.x, rtol=0, atol=1e-9)


@pytest.mark.parametrize("tab", [DOPRI5, DOP853], ids=lambda t: t.name)
def test_rolled_and_unrolled_stages_agree(tab):
    # from m = 3 on the stages run in a rolled loop; both forms are the same step
    sc = mascot.scenario_from_dict(mascot._cases.third_order_spec(t1=1.0))
    _, _, closed, y0 = mascot._simulate.initial_values(sc.network, sc.x0, xi0=sc.xi0)
    y = tuple(jnp.asarray(a) for a in y0)
    f = closed.rhs(0.1, y)
    # a step long enough for y_new - y_s to stand above rounding (DOP853 at h = 1e-3: 1e-17)
    rolled = _explicit.attempt(tab, closed, 0.1, y, f, 1e-2, unroll=False)
    unrolled = _explicit.attempt(tab, closed, 0.1, y, f, 1e-2, unroll=True)
    assert (rolled[2] is None) == (tab.e_low is None) == (unrolled[2] is None)
    for a, b in zip(jax.tree.leaves(rolled[:5]), jax.tree.leaves(unrolled[:5]), strict=True):
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-12, atol=1e-14)
    # h |lambda| comes from differences of nearly equal stages: rounding shows
    np.testing.assert_allclose(float(rolled[5]), float(unrolled[5]), rtol=1e-3)
    assert float(rolled[5]) > 0


@pytest.mark.parametrize(
    "solver, kind, explicit",
    [
        ({}, mascot.AutoSwitch, "DOP853"),
        ({"explicit": "DOPRI5"}, mascot.AutoSwitch, "DOPRI5"),
        ({"method": "rosenbrock"}, mascot.RosenbrockW, None),
    ],
)
def test_scenario_solver_section(solver, kind, explicit):
    spec = mascot._cases.third_order_spec(t1=1.0)
    spec["solver"] = {**spec.get("solver", {}), **solver}
    sc = mascot.scenario_from_dict(spec)
    assert type(sc.solver) is kind
    assert getattr(sc.solver, "explicit", None) == explicit
    # the resolved document names the pair, and reads back to the same solver
    assert sc.spec["solver"].get("explicit") == explicit
    again = mascot.scenario_from_dict(sc.spec)
    assert again.solver == sc.solver


def test_scenario_explicit_pair_needs_the_switching_method():
    spec = mascot._cases.third_order_spec(t1=1.0)
    spec["solver"] = {"method": "rosenbrock", "explicit": "DOPRI5"}
    with pytest.raises(
        MascotError, match="solver.explicit: applies to method = 'auto' or 'multirate' only"
    ):
        mascot.scenario_from_dict(spec)


def test_rolled_stages_on_demand_give_the_same_run():
    # unroll=False at m = 2: the rolled loop, the same steps and solution
    net = ring_network()
    runs = [
        mascot.simulate(
            net, 2.0, X0, ts=TS[:21], solver=mascot.AutoSwitch(stiff=ROSENBROCK, unroll=u)
        )
        for u in (True, False)
    ]
    assert runs[0].stats["steps"] == runs[1].stats["steps"]
    np.testing.assert_allclose(runs[0].x, runs[1].x, rtol=0, atol=1e-11)
