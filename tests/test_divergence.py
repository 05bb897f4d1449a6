"""A run that cannot continue stops with a message naming the time, the agent and the signal,
and keeps what it computed."""

import jax.numpy as jnp
import numpy as np
import pytest

import mascot


def exploding_network():
    """Agent 2's disturbance grows like exp(t^2): no bounded controller keeps up (Assumption 1
    requires bounded disturbances), so its state overflows."""
    reg = mascot.FunctionRegressor([lambda x: jnp.sin(x[:1])], dim=1)
    calm = mascot.Agent(reg, gains=[1.0], theta=[0.5])
    wild = mascot.Agent(
        reg,
        gains=[1.0],
        theta=[0.5],
        disturbance=mascot.FunctionDisturbance(lambda t: jnp.exp(t**2)[None] * 1e3),
    )
    topo = mascot.Topology.ring(3)
    return mascot.Network(
        topo,
        [calm, wild, calm],
        mascot.BacksteppingDesign(1.0, 0.5, 1.0),
        mascot.ReferenceGenerator([1.0]),
    )


def test_divergence_names_time_agent_and_signal():
    net = exploding_network()
    # the step size shrinks without bound as the disturbance grows: a step budget ends the run
    with pytest.raises(mascot.DivergenceError) as err:
        mascot.simulate(
            net, 40.0, np.array([[0.1], [0.2], [0.3]]), solver=mascot.RosenbrockW(max_steps=30_000)
        )
    msg = str(err.value)
    assert "agent 2" in msg and "signal" in msg and "t = " in msg
    r = err.value.result
    assert not r.complete and r.diverged["agent"] == 2
    assert 0 < r.t_final < 40.0
    assert r.ts.size > 1 and r.ts[-1] <= r.t_final  # what was computed up to then is kept
    ds = r.to_xarray()
    assert ds.attrs["complete"] == 0 and ds.attrs["diverged_agent"] == 2
    assert np.all(np.isfinite(ds["x"].values))


def test_max_steps_stops_cleanly_without_throw():
    net = exploding_network()
    r = mascot.simulate(
        net,
        40.0,
        np.array([[0.1], [0.2], [0.3]]),
        solver=mascot.RosenbrockW(max_steps=20),
        throw=False,
    )
    assert not r.complete
    assert "maximum number of steps" in r.message
    assert r.stats["steps"] == 20
    # even without a rejected step the message says which agent and signal limit the step
    assert r.diverged["agent"] in (1, 2, 3) and f"agent {r.diverged['agent']}, signal" in r.message
