"""The neighbour coupling in the linear solves: the dense capacitance solve and its Krylov
(GMRES, sparse products) form give the same integration, and dropping the coupling costs steps."""

import numpy as np
import pytest

import mascot
from mascot._cases import random_example2_spec

SPEC = random_example2_spec(24, t1=0.3, seed=3, points=7)


@pytest.fixture(scope="module")
def runs():
    sc = mascot.scenario_from_dict(SPEC)
    out = {}
    for coupling in ("exact", "krylov", "none"):
        solver = mascot.RosenbrockW(rtol=1e-7, atol=1e-10, coupling=coupling)
        out[coupling] = mascot.simulate(sc.network, sc.t1, sc.x0, ts=sc.ts, solver=solver)
    return out


def test_krylov_coupling_is_the_exact_solve(runs):
    exact, krylov = runs["exact"], runs["krylov"]
    np.testing.assert_allclose(krylov.x, exact.x, rtol=0, atol=1e-9)
    assert krylov.stats["accepted_steps"] == exact.stats["accepted_steps"]


def test_without_coupling_the_solver_needs_more_steps(runs):
    # the block-diagonal W misses the stiff coupling through s_i: the step size is then limited
    none, exact = runs["none"], runs["exact"]
    np.testing.assert_allclose(none.x, exact.x, rtol=0, atol=1e-4)
    assert none.stats["accepted_steps"] > 2 * exact.stats["accepted_steps"]


def test_unknown_coupling_is_refused():
    with pytest.raises(mascot.MascotError, match="coupling must be 'auto', 'exact', 'krylov'"):
        mascot.RosenbrockW(coupling="gmres")


def test_small_networks_that_differ_in_edges_share_one_compiled_loop():
    """A small network's neighbour sums use the dense adjacency only: its closed loop carries
    no edge lists, so S1 (6 edges) and S2 (5) have the same array shapes and one compiled
    loop serves both; a large network (sparse sums) keeps its edges."""
    import equinox as eqx
    import jax

    from mascot._simulate import initial_values

    def shapes(network, x0):
        closed = initial_values(network, x0)[2]
        arrays, static = eqx.partition(closed, eqx.is_array)
        return [a.shape for a in jax.tree.leaves(arrays)], static, closed

    s1 = mascot.paper_scenario("example1_s1", t1=1.0)
    s2 = mascot.paper_scenario("example1_s2", t1=1.0)
    assert s1.network.topology.edges() != s2.network.topology.edges()
    (a1, st1, c1), (a2, st2, _) = shapes(s1.network, s1.x0), shapes(s2.network, s2.x0)
    assert a1 == a2 and st1 == st2 and c1.senders is None
    big = mascot.scenario_from_dict(random_example2_spec(120, t1=0.1, seed=1, points=3))
    closed = shapes(big.network, big.x0)[2]
    assert closed.dense is None and closed.senders.shape == (
        big.network.topology.edges().__len__(),
    )
