"""Networks of other orders and graphs: m = 1 and m = 3 reach consensus."""

import jax.numpy as jnp
import numpy as np

import mascot


def first_order_agent(i):
    reg = mascot.FunctionRegressor([lambda x: jnp.stack([jnp.sin(x[0]), x[0]])], dim=2)
    return mascot.Agent(
        reg,
        gains=[(-1) ** i * (0.5 + 0.2 * i)],
        theta=[0.5, -0.3 * i],
        disturbance=mascot.Sinusoid([0.2 * i]),
    )


def test_first_order_network_converges():
    topo = mascot.Topology.ring(4)
    net = mascot.Network(
        topo,
        [first_order_agent(i) for i in range(1, 5)],
        mascot.BacksteppingDesign(2.0, 0.5, 1.0),
        mascot.ReferenceGenerator([1.0]),
    )
    x0 = np.array([[1.0], [-1.0], [0.5], [2.0]])
    r = mascot.simulate(net, 30.0, x0)
    assert r.complete
    assert r.spread[-1] < r.spread[0] / 100


def test_first_order_rooted_network_converges_to_gamma():
    # the root tracks gamma only as fast as epsilon(t) decays (its robust term is of size
    # epsilon): a faster schedule than the paper's exp(-0.05 t) keeps the test short
    topo = mascot.Topology.star(4)
    net = mascot.Network(
        topo,
        [first_order_agent(i) for i in range(1, 5)],
        mascot.BacksteppingDesign(2.0, 0.5, 1.0, epsilon=mascot.ExponentialDecay(rate=0.3)),
        mascot.ReferenceGenerator([1.0], root_gamma=0.3),
    )
    r = mascot.simulate(net, 25.0, np.array([[1.0], [-1.0], [0.5], [2.0]]))
    err = np.abs(r.y - 0.3).max(axis=1)
    assert err[-1] < 0.01 and err[-1] < err[0] / 100


def test_third_order_network_converges():
    topo = mascot.Topology.from_edges([(1, 2), (2, 3), (3, 1)])
    agents = [mascot.third_order_agent(i) for i in range(1, 4)]
    net = mascot.Network(
        topo,
        agents,
        mascot.BacksteppingDesign(3.0, 0.5, 1.0),
        mascot.ReferenceGenerator(mascot.binomial_lambda(3)),
    )
    x0 = np.array([[0.6, 0.0, 0.0], [-0.4, 0.1, 0.0], [0.2, 0.0, 0.0]])
    # consensus, not integration accuracy, is under test: a looser tolerance keeps it quick
    r = mascot.simulate(net, 15.0, x0, solver=mascot.RosenbrockW(rtol=1e-6, atol=1e-9))
    assert r.complete
    assert r.spread[-1] < r.spread[0] / 20
    assert mascot.metrics(r).all_finite
