"""Point 6 of the design: an agent's control input depends on its neighbours only through
s_i = sum_j a_ij y_j."""

import jax.numpy as jnp
import numpy as np
import pytest

import mascot
from mascot._simulate import initial_values


@pytest.fixture(scope="module")
def loop():
    sc = mascot.paper_scenario("example2")
    _, _, closed, y0 = initial_values(sc.network, sc.x0, xi0=sc.xi0)
    rng = np.random.default_rng(0)
    y = tuple(jnp.asarray(a + 0.3 * rng.normal(size=a.shape)) for a in y0)
    return sc.network, closed, y


def _u(closed, y):
    _, u = closed.rhs_and_control(jnp.asarray(1.3), y)
    return np.asarray(closed.scatter(list(u)))


def test_non_output_states_of_others_do_not_enter(loop):
    network, closed, y = loop
    u0 = _u(closed, y)
    w = np.asarray(y[0])
    rng = np.random.default_rng(1)
    for i in range(network.n):
        others = [j for j in range(network.n) if j != i]
        w2 = w.copy()
        w2[others, 1:] += rng.normal(scale=5.0, size=(len(others), w.shape[1] - 1))
        u = _u(closed, (jnp.asarray(w2),))
        assert u[i] == u0[i], f"agent {i + 1}'s u changed when only others' non-outputs changed"
        assert np.all(u[others] != u0[others])  # the perturbation itself is not vacuous


def test_outputs_enter_only_through_the_neighbour_sum(loop):
    network, closed, y = loop
    u0 = _u(closed, y)
    A = network.topology.adjacency
    w = np.asarray(y[0])
    for j in range(network.n):
        w2 = w.copy()
        w2[j, 0] += 0.7
        u = _u(closed, (jnp.asarray(w2),))
        for i in range(network.n):
            if i == j:
                continue
            if A[i, j] > 0:
                assert u[i] != u0[i], f"agent {i + 1} hears agent {j + 1} but u did not change"
            else:
                assert u[i] == u0[i], f"agent {i + 1} does not hear {j + 1} but u changed"


def test_equal_neighbour_sums_give_equal_controls(loop):
    """Two different neighbour outputs with the same weighted sum give the same u_i."""
    network, closed, y = loop
    # agent 5 hears agents 1 and 4 (weights 1): move y_1 up and y_4 down by the same amount.
    w = np.asarray(y[0]).copy()
    u0 = _u(closed, (jnp.asarray(w),))
    w[0, 0] += 0.4
    w[3, 0] -= 0.4
    u = _u(closed, (jnp.asarray(w),))
    assert u[4] == pytest.approx(u0[4], rel=1e-13, abs=1e-13)


def test_over_a_channel_a_controller_reads_only_the_held_values(loop):
    """With a channel, between events agent i's whole field (plant and controller) is the same
    whatever any other agent's state is: it reads its neighbours only through the values it
    holds, and the solvers' coupling df_i/ds_i is zero."""
    from mascot._practice._field import PracticalLoop

    network, closed, y = loop
    for options in (
        {"channel": mascot.Channel(0.02, delay=0.01)},
        {"control": mascot.SampledControl(0.01)},
        {"control": mascot.SampledControl(0.01), "channel": mascot.Channel(0.02)},
    ):
        field = PracticalLoop(network, closed, **options)
        ext = field.initial_state(tuple(np.asarray(a) for a in y))
        field = field.given(field.initial_events(0.0, ext))
        t = jnp.asarray(1.3)
        f0, u0 = field.rhs_and_control(t, tuple(map(jnp.asarray, ext)))
        f0 = np.asarray(f0[0])
        rng = np.random.default_rng(2)
        for i in range(network.n):
            others = [j for j in range(network.n) if j != i]
            w2 = ext[0].copy()
            w2[others] += rng.normal(scale=3.0, size=(len(others), w2.shape[1]))
            f, _ = field.rhs_and_control(t, (jnp.asarray(w2),))
            f = np.asarray(f[0])
            assert np.array_equal(f[i], f0[i]), f"{list(options)}: agent {i + 1} saw others"
            assert not np.array_equal(f[others], f0[others])
        *_, f_s = field.linearise(t, tuple(map(jnp.asarray, ext)))
        assert np.all(np.asarray(f_s[0]) == 0.0)
