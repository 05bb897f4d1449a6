"""A run advances in rounds of steps (for progress reports): cutting it there changes nothing,
and a round stops exactly at its step limit."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import sine_ring_network as network

import mascot
import mascot._simulate as sim
from mascot._solver import _driver
from mascot._solver._loop import KINDS, compiled_advance
from mascot._solver._state import initial_state, unfinished

ROSENBROCK = mascot.RosenbrockW(rtol=1e-7, atol=1e-10)
SOLVERS = pytest.mark.parametrize(
    "solver", [ROSENBROCK, mascot.AutoSwitch(stiff=ROSENBROCK)], ids=["rosenbrock", "auto"]
)
X0 = np.array([[0.5], [-0.5], [1.0]])
TS = np.linspace(0.0, 4.0, 21)


def start(solver):
    net = network()
    _, _, closed, y0 = sim.initial_values(net, X0)
    state = initial_state(
        closed.layouts,
        0.0,
        tuple(jnp.asarray(a) for a in y0),
        jnp.asarray(TS),
        stiff=solver.starts_stiff,
    )
    return closed, state


def one_piece(solver):
    """The run as one call of the compiled loop without a step limit (for a switching solver,
    one such call of each kind's loop until the run switches)."""
    closed, state = start(solver)
    t_end = jnp.asarray(4.0)
    if len(solver.kinds) == 1:
        return compiled_advance(closed, solver, state, t_end)
    while bool(unfinished(state, t_end)):
        state = compiled_advance(closed, solver, state, t_end, None, KINDS[int(state.stiff)])
    return state


@SOLVERS
def test_rounds_of_steps_give_the_run_in_one_piece(monkeypatch, solver):
    monkeypatch.setattr(_driver, "FIRST_ROUND_STEPS", 7)
    monkeypatch.setattr(_driver, "next_round", lambda steps, seconds: 7)
    seen = []
    r = mascot.simulate(
        network(), 4.0, X0, ts=TS, solver=solver, progress=lambda t, t1: seen.append(t)
    )
    whole = one_piece(solver)
    assert r.stats["steps"] == int(whole.steps)
    # one report per round of 7 steps, in increasing time, the last one at t1; the run ends
    # with the recording of its last point, which takes a round of its own when the last step
    # completes a round. A switching run also ends a round where it switches between its two
    # loops (explicit and implicit steps)
    rounds = int(whole.steps) // 7 + 1
    switches = r.stats["switches"]
    assert switches == int(whole.switches)
    assert rounds <= len(seen) <= rounds + switches
    if len(solver.kinds) > 1:
        assert switches > 0 and len(seen) > rounds
    assert np.all(np.diff(seen) >= 0) and seen[-1] == 4.0
    np.testing.assert_allclose(r.x, np.asarray(whole.saved[0])[:, :, :1], rtol=0, atol=1e-12)
    np.testing.assert_allclose(r.peak_u, np.asarray(whole.peak_u[0]), rtol=1e-12)


@SOLVERS
def test_a_round_stops_at_its_step_limit(solver):
    closed, state = start(solver)
    part = compiled_advance(closed, solver, state, jnp.asarray(4.0), jnp.asarray(5))
    assert int(part.steps) == 5 and 0.0 < float(part.t) < 4.0
    more = compiled_advance(closed, solver, part, jnp.asarray(4.0), part.steps + 5)
    assert int(more.steps) == 10 and float(more.t) > float(part.t)


def test_round_lengths_double_while_rounds_are_short():
    assert _driver.next_round(64, 0.01) == 128
    assert _driver.next_round(64, 2 * _driver.ROUND_SECONDS) == 64
    assert _driver.next_round(_driver.MAX_ROUND_STEPS, 0.0) == _driver.MAX_ROUND_STEPS


def test_round_lengths_halve_when_rounds_take_over_twice_the_target():
    assert _driver.next_round(256, 2.5 * _driver.ROUND_SECONDS) == 128
    assert _driver.next_round(_driver.FIRST_ROUND_STEPS, 10.0) == _driver.FIRST_ROUND_STEPS
    # an ensemble's workers aim at shorter rounds with the same rule
    assert _driver.next_round(256, 0.6, 0.25) == 128
    assert _driver.next_round(256, 0.4, 0.25) == 256
    assert _driver.next_round(256, 0.1, 0.25) == 512


def test_the_initial_state_compiles_nothing():
    """The initial loop state is built on the host and transferred: JAX operations would each
    compile a small program in a new process (0.34 s of a cold run). Every leaf is a strongly
    typed array of the types the loop returns."""
    compiled = []

    def listener(event, duration, **kwargs):
        if event.endswith("backend_compile_duration"):
            compiled.append(kwargs.get("fun_name"))

    _, _, closed, y0 = sim.initial_values(network(), X0)
    jax.monitoring.register_event_duration_secs_listener(listener)
    try:
        # shapes no other test used: a JAX operation would have to compile here
        state = initial_state(closed.layouts, 0.25, y0, np.linspace(0.25, 1.0, 29), stiff=False)
    finally:
        jax.monitoring.unregister_event_duration_listener(listener)
    assert compiled == []
    for leaf in jax.tree.leaves(state):
        assert isinstance(leaf, jax.Array) and not leaf.weak_type
        assert leaf.dtype in (jnp.float64, jnp.int64, jnp.bool_), leaf.dtype
    assert float(state.t) == float(state.t_prev) == 0.25 and not bool(state.stiff)
    assert state.saved[0].shape == (29,) + y0[0].shape and np.isnan(state.saved[0]).all()
    assert state.jac[0].shape == y0[0].shape + y0[0].shape[-1:]
    assert int(state.jac_age) == 10**9 and int(state.status) == 0 and float(state.h) == -1.0
