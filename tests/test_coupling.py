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
