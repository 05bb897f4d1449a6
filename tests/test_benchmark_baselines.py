"""The benchmark baselines solve mascot's ODE: their plain right-hand sides (NumPy, by hand for
m = 2 and SymPy-derived for m = 3; and the same in jax.numpy) equal mascot's closed-loop field
at the initial state and at random states, entry by entry after mapping the state layouts."""

from __future__ import annotations

import sys
from pathlib import Path

import jax
import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import mascot  # noqa: E402
from benchmarks import baselines  # noqa: E402
from mascot._network import ClosedLoop  # noqa: E402

CASES = ["example1_s1", "example1_s2", "example2", "third_order"]


def _scenario(name):
    if name == "third_order":
        return mascot.scenario_from_dict(mascot._cases.third_order_spec(t1=20.0))
    return mascot.paper_scenario(name, t1=30.0, seed=0)


def _maps(P, closed):
    """For each mascot group: (agent indices, my column of each of mascot's entries)."""
    mine = {name: j for j, name in enumerate(P.names())}
    out = []
    for g in closed.groups:
        names = g.layout.names()
        assert sorted(names) == sorted(mine), (names, P.names())
        out.append((np.asarray(g.index), np.array([mine[nm] for nm in names])))
    return out


def _mascot_rhs(rhs, maps, P, t, Y):
    """mascot's field at my state `Y` (n, W), returned in my layout."""
    y = tuple(Y[idx][:, cols] for idx, cols in maps)
    dy = rhs(t, tuple(mascot_arr(a) for a in y))
    out = np.zeros_like(Y)
    for (idx, cols), d in zip(maps, dy, strict=True):
        out[np.ix_(idx, cols)] = np.asarray(d)
    return out


def mascot_arr(a):
    import jax.numpy as jnp

    return jnp.asarray(a)


def _random_state(P, rng):
    Y = P.y0().reshape(P.n, P.W).copy()
    names = P.names()
    for j, nm in enumerate(names):
        if nm.startswith(("x_", "xi_")):
            Y[:, j] = rng.normal(scale=1.0, size=P.n)
        elif nm.startswith("zeta"):
            Y[:, j] = rng.uniform(0.0, 1.0, size=P.n)
        elif nm.startswith("k_"):
            Y[:, j] = rng.normal(scale=2.0, size=P.n)
        else:
            Y[:, j] = rng.normal(scale=0.5, size=P.n)
    return Y


def _close(a, b):
    scale = np.maximum(1.0, np.abs(b))
    return np.max(np.abs(a - b) / scale)


@pytest.mark.parametrize("name", CASES)
def test_plain_rhs_matches_mascot(name):
    sc = _scenario(name)
    P = baselines.problem_from_scenario(sc)
    closed = ClosedLoop(sc.network, P.gamma)
    maps = _maps(P, closed)
    rhs = jax.jit(lambda t, y: closed.rhs(t, y))
    f_np = baselines.numpy_rhs(P)
    rng = np.random.default_rng(1)
    # the initial state, then random states at random times
    states = [(0.0, P.y0().reshape(P.n, P.W))]
    states += [(float(rng.uniform(0.0, 30.0)), _random_state(P, rng)) for _ in range(3)]
    for t, Y in states:
        ref = _mascot_rhs(rhs, maps, P, t, Y)
        got = f_np(t, Y.reshape(-1)).reshape(P.n, P.W)
        assert _close(got, ref) < 1e-9, (t, np.abs(got - ref).max())
    # vectorized evaluation (SciPy's vectorized=True) agrees column by column
    Ys = np.stack([Y.reshape(-1) for _, Y in states[1:]], axis=1)
    cols = f_np(states[1][0], Ys)
    assert cols.shape == Ys.shape
    one = f_np(states[1][0], Ys[:, 0])
    assert np.allclose(cols[:, 0], one, rtol=1e-13, atol=0)


@pytest.mark.parametrize("name", ["example1_s2", "example2", "third_order"])
def test_jax_rhs_matches_numpy(name):
    sc = _scenario(name)
    P = baselines.problem_from_scenario(sc)
    f_np, f_jx = baselines.numpy_rhs(P), baselines.jax_rhs(P)
    rng = np.random.default_rng(2)
    Y = _random_state(P, rng).reshape(-1)
    a = f_np(3.7, Y)
    b = np.asarray(f_jx(3.7, mascot_arr(Y)))
    assert _close(b, a) < 1e-11


def test_problem_numbers_match_the_network():
    for name in CASES:
        sc = _scenario(name)
        P = baselines.problem_from_scenario(sc)
        for i, agent in enumerate(sc.network.agents):
            assert np.allclose(P.gains[i], np.asarray(agent.gains))
            assert np.allclose(P.theta[i], np.asarray(agent.theta))
