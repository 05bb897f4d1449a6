"""Multirate steps: a part of the network integrated on its own with its outside neighbours as
a forcing, and whole runs against the single-rate solver."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import mascot
from mascot._cases import random_example2_spec
from mascot._simulate import initial_values
from mascot._solver._forcing import Forced, Forcing
from mascot._solver._multirate_run import (
    PROBE_EVERY,
    PROBE_MAX,
    _Graph,
    part_size,
    probe_interval,
)
from mascot._solver._multirate_steps import hermite_coefficients


def _closed(n, seed=0):
    sc = mascot.scenario_from_dict(random_example2_spec(n, t1=0.2, seed=seed, points=5))
    gam, _, closed, y0 = initial_values(sc.network, sc.x0)
    rng = np.random.default_rng(seed)
    y = np.asarray(y0[0]) + rng.normal(scale=0.3, size=y0[0].shape)
    return sc, closed, y


def _outside_sums(adjacency, x1, idx):
    """``sum_{j not in idx} a_ij x_j1`` for the agents ``idx`` (the NumPy oracle)."""
    outside = np.ones(adjacency.shape[0], bool)
    outside[idx] = False
    return adjacency[idx][:, outside] @ x1[outside]


@pytest.mark.parametrize(
    "n, real, slots",
    [(24, 9, 16), (300, 9, 16), (300, 110, 128)],  # dense sums; sparse; a part with edges
)
def test_a_part_with_the_rest_as_forcing_is_the_network(n, real, slots):
    sc, closed, y = _closed(n)
    adjacency = np.asarray(sc.network.topology.adjacency)
    rng = np.random.default_rng(1)
    agents = np.sort(rng.choice(n, size=real, replace=False))
    idx = np.concatenate([agents, np.full(slots - real, agents[0])])  # padded with copies
    links = _Graph(closed.n, *closed.edges()).links(idx, real, closed.dense_links(slots))
    if slots <= 100:
        np.testing.assert_array_equal(links[:real, :real], adjacency[agents][:, agents])
    else:
        dense = np.zeros((slots, slots))
        np.add.at(dense, (links[1], links[0]), links[2])
        np.testing.assert_array_equal(dense[:real, :real], adjacency[agents][:, agents])
        assert links[0].size % (4 * slots) == 0
    coef = np.zeros((idx.size, 4))
    coef[:, 0] = _outside_sums(adjacency, y[:, 0], idx)
    t = jnp.asarray(0.37)
    links = jax.tree.map(jnp.asarray, links)
    part = Forced(closed.subset(jnp.asarray(idx), links), Forcing(jnp.asarray(coef), t, t))
    f_full = np.asarray(closed.rhs(t, (jnp.asarray(y),))[0])
    f_part = np.asarray(part.rhs(t, (jnp.asarray(y[idx]),))[0])
    # the padding slots are copies of the first agent
    np.testing.assert_allclose(f_part, f_full[idx], rtol=1e-13, atol=1e-12)


def test_a_forcing_that_changes_in_time_enters_df_dt():
    _, closed, y = _closed(24)
    idx = jnp.arange(5)
    rng = np.random.default_rng(2)
    coef = jnp.asarray(rng.normal(size=(5, 4)))
    dense = jnp.asarray(rng.uniform(0, 1, size=(5, 5)) * (1 - np.eye(5)))
    part = Forced(closed.subset(idx, dense), Forcing(coef, jnp.asarray(0.2), jnp.asarray(0.05)))
    w = (jnp.asarray(y[:5]),)
    t = jnp.asarray(0.23)
    _, _, _, f_t, _ = part.linearise(t, w)
    d = 1e-6
    fd = (part.rhs(t + d, w)[0] - part.rhs(t - d, w)[0]) / (2 * d)
    np.testing.assert_allclose(np.asarray(f_t[0]), np.asarray(fd), rtol=1e-6, atol=1e-6)
    # and the forcing's own derivative is what makes the difference
    still = Forced(
        closed.subset(idx, dense),
        Forcing(coef.at[:, 1:].set(0.0), part.forcing.t0, part.forcing.h),
    )
    _, _, _, f_t0, _ = still.linearise(t, w)
    assert np.max(np.abs(np.asarray(f_t[0] - f_t0[0]))) > 1e-3


def test_hermite_coefficients_reproduce_a_cubic():
    p = np.polynomial.Polynomial([0.3, -1.2, 0.7, 2.1])
    t0, h = 0.4, 0.25
    dp = p.deriv()
    c = np.asarray(hermite_coefficients(h, p(t0), dp(t0), p(t0 + h), dp(t0 + h)))
    for th in (0.0, 0.3, 0.8, 1.0):
        assert np.polyval(c[::-1], th) == pytest.approx(p(t0 + th * h), abs=1e-13)


def test_part_sizes_are_powers_of_four_then_of_two_up_to_the_network():
    ks = (1, 16, 17, 64, 65, 256, 257, 300, 513, 3000)
    sizes = [16, 16, 64, 64, 256, 256, 512, 512, 1024, 4096]
    assert [part_size(k, 10_000) for k in ks] == sizes
    assert part_size(40, 24) == 24 and part_size(5000, 6000) == 6000


def test_probes_of_the_other_kind_back_off_while_they_lose():
    every, seen = PROBE_EVERY, []
    for _ in range(7):
        every = probe_interval(every, won=False)
        seen.append(every)
    assert seen == [32, 64, 128, 256, 256, 256, 256] and PROBE_MAX == 256
    assert probe_interval(256, won=True) == probe_interval(64, won=True) == PROBE_EVERY == 16


@pytest.fixture(scope="module")
def runs():
    sc = mascot.scenario_from_dict(random_example2_spec(40, t1=0.4, seed=5, points=9))
    kw = dict(ts=sc.ts, throw=False)
    single = mascot.simulate(sc.network, sc.t1, sc.x0, solver=sc.solver, **kw)
    multi = mascot.simulate(sc.network, sc.t1, sc.x0, solver=mascot.Multirate(), **kw)
    return sc, single, multi


def test_multirate_agrees_with_the_single_rate_run(runs):
    sc, single, multi = runs
    assert single.complete and multi.complete, multi.message
    np.testing.assert_allclose(multi.ts, single.ts)
    # both are about 1e-10 from a run at 100x tighter tolerances in x_1, 2e-9 in every state
    np.testing.assert_allclose(multi.x[..., 0], single.x[..., 0], rtol=0, atol=1e-8)
    np.testing.assert_allclose(multi.x, single.x, rtol=0, atol=1e-7)


def test_multirate_takes_fewer_agent_steps(runs):
    sc, single, multi = runs
    s = multi.stats
    assert s["parts"] > 0 and 0 < s["largest_part"] <= sc.network.n
    assert s["agent_steps"] < 0.8 * single.stats["accepted_steps"] * sc.network.n
    assert s["solver"].startswith("Multirate(")
    # both kinds of coarse step were taken: now and then a step tries the other kind
    assert s["steps"] > 16 and 0 < s["explicit_steps"] < s["steps"]


@pytest.mark.parametrize(
    "kw, match",
    [
        ({"fraction": 0.3, "capacity": 0.2}, "need 0 < fraction < capacity <= 1"),
        ({"capacity": 1.5}, "capacity must be at most 1, got 1.5"),
        ({"fraction": 1.0}, "fraction must be below 1"),
        ({"fraction": -0.1}, "fraction must be > 0"),
        ({"halo": 1}, "halo must be True or False"),
        ({"fine": mascot.RosenbrockW()}, "fine must be an AutoSwitch, got RosenbrockW"),
    ],
)
def test_bad_settings_are_refused(kw, match):
    with pytest.raises(mascot.MascotError, match=match):
        mascot.Multirate(**kw)


@pytest.mark.parametrize(
    "kw, n, expected",
    [
        ({}, 40, (0.05, 0.2)),
        ({}, 2000, (0.05, 0.2)),
        ({}, 10_000, (0.01, 0.05)),
        ({}, 100_000, (0.001, 0.005)),
        ({"fraction": 0.1}, 10_000, (0.1, 0.4)),
        ({"fraction": 0.3}, 10_000, (0.3, 1.0)),
        ({"capacity": 0.1}, 1000, (0.025, 0.1)),
        ({"capacity": 0.1}, 10_000, (0.01, 0.1)),
        ({"fraction": 0.02, "capacity": 0.03}, 10_000, (0.02, 0.03)),
    ],
)
def test_default_shares_follow_the_network_size(kw, n, expected):
    """About 100 agents above the tolerance and parts of at most 500 by default; a share
    given alone sets the other so that fraction < capacity."""
    fraction, capacity = mascot.Multirate(**kw).shares(n)
    assert (fraction, capacity) == pytest.approx(expected)
    assert 0 < fraction < capacity <= 1


def test_agents_of_two_structures_are_refused():
    sc = mascot.paper_scenario("example2", t1=0.1)
    one = mascot.FunctionRegressor(
        [lambda x: jnp.cos(x[:1]), lambda x: x[:1] * jnp.sin(x[1:2])], dim=1
    )
    two = mascot.FunctionRegressor(
        [lambda x: jnp.stack([jnp.cos(x[0]), x[0]]), lambda x: jnp.stack([x[1], x[0]])], dim=2
    )
    agents = [
        mascot.Agent(one if i < 3 else two, gains=[1.0, 1.0], theta=[0.5] * (1 if i < 3 else 2))
        for i in range(5)
    ]
    network = mascot.Network(sc.network.topology, agents, sc.network.design, sc.network.reference)
    with pytest.raises(mascot.MascotError, match="Multirate needs agents that share one structure"):
        mascot.simulate(network, 0.1, sc.x0, solver=mascot.Multirate())
    jax.clear_caches()


@pytest.mark.parametrize("second", [True, False])  # DOP853's two estimates, DOPRI5's one
def test_an_agent_whose_coarse_step_is_not_finite_has_an_infinite_error(second):
    """A NaN estimate fails every comparison and the pair's combination would map it to 0:
    the agent would be taken as integrated to the tolerance."""
    from mascot._solver._multirate_steps import agent_errors

    y = (jnp.ones((4, 3)),)
    y_new = (jnp.ones((4, 3)).at[1, 2].set(jnp.nan).at[3, 0].set(jnp.inf),)
    err = (jnp.full((4, 3), 1e-12).at[1].set(jnp.nan),)
    e = np.asarray(agent_errors(mascot.Multirate(), err, err if second else None, y, y_new))
    assert np.isinf(e[1]) and np.isinf(e[3])
    assert np.all(np.isfinite(e[[0, 2]])) and np.all(e[[0, 2]] < 1)


def test_a_scenario_file_asks_for_multirate_steps():
    spec = random_example2_spec(150, t1=0.1, seed=0, points=3)
    spec["solver"] = {"method": "multirate", "explicit": "DOPRI5", "rtol": 1e-7}
    sc = mascot.scenario_from_dict(spec)
    assert isinstance(sc.solver, mascot.Multirate)
    assert sc.solver.fine.explicit == "DOPRI5" and sc.solver.rtol == 1e-7
    assert sc.spec["solver"]["method"] == "multirate"
    again = mascot.scenario_from_text(sc.to_toml())
    assert again.solver == sc.solver
    assert sc.solver.fraction is None and sc.solver.shares(150) == (0.05, 0.2)


def test_a_scenario_file_sets_the_shares():
    spec = random_example2_spec(150, t1=0.1, seed=0, points=3)
    spec["solver"] = {"method": "multirate", "fraction": 0.02}
    sc = mascot.scenario_from_dict(spec)
    assert (sc.solver.fraction, sc.solver.capacity) == (0.02, None)
    assert sc.solver.shares(150) == pytest.approx((0.02, 0.08))
    assert sc.spec["solver"]["fraction"] == 0.02 and "capacity" not in sc.spec["solver"]
    assert mascot.scenario_from_text(sc.to_toml()).solver == sc.solver


def test_ensembles_refuse_multirate_steps():
    sc = mascot.paper_scenario("example2", t1=0.1)
    with pytest.raises(mascot.MascotError, match="solver Multirate is for single large networks"):
        mascot.simulate_ensemble(
            sc.network, 0.1, np.stack([sc.x0, sc.x0]), solver=mascot.Multirate()
        )


def test_a_run_out_of_steps_raises_with_the_partial_result(runs):
    sc, _, _ = runs
    solver = mascot.Multirate(fine=mascot.AutoSwitch(stiff=mascot.RosenbrockW(max_steps=5)))
    with pytest.raises(mascot.DivergenceError, match="reached the maximum number of steps") as e:
        mascot.simulate(sc.network, sc.t1, sc.x0, ts=sc.ts, solver=solver)
    partial = e.value.result
    assert not partial.complete and partial.stats["steps"] <= 5
    assert np.all(np.isfinite(partial.x)) and partial.ts.size >= 1
