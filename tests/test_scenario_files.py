"""The shipped scenario files simulate as they should: the paper's cases exactly as
`mascot reproduce` runs them, and the further networks with their expected behaviour. Horizons
are short; each file's structure is compiled once."""

import numpy as np
import pytest
import xarray as xr
from helpers import SCENARIOS, run_cli, scenario_document

import mascot
from mascot._scenario._load import scenario_from_dict


def states_of(result) -> np.ndarray:
    """Every closed-loop state on the output grid, agents in order: (T, n, W)."""
    return np.asarray(result.closed.scatter([np.asarray(s) for s in result.states], axis=1))


def test_paper_files_give_the_trajectories_of_reproduce():
    # One test for the three cases, so that S1 and S2 (one structure) compile once.
    for name, t1 in (("example1_s1", 0.05), ("example1_s2", 0.05), ("example2", 0.5)):
        doc = scenario_document(name, t1=t1)
        from_file = scenario_from_dict(doc, source=name).simulate()
        reproduced = mascot.paper_scenario(name, t1=t1, seed=0).simulate()
        assert from_file.complete and reproduced.complete, name
        np.testing.assert_array_equal(from_file.ts, reproduced.ts)
        a, b = states_of(from_file), states_of(reproduced)
        assert a.shape == b.shape and np.all(np.isfinite(a))
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-9, err_msg=name)
        np.testing.assert_allclose(from_file.peak_u, reproduced.peak_u, rtol=0, atol=1e-9)


def test_reproduce_and_run_write_the_same_trajectory(tmp_path, capsys):
    path = tmp_path / "example2.toml"
    text = (SCENARIOS / "example2.toml").read_text(encoding="utf-8")
    path.write_text(text.replace("t1 = 30.0", "t1 = 0.5"), encoding="utf-8")
    code, _, err = run_cli(["run", path, "--out", tmp_path / "run", "--quiet"], capsys)
    assert code == 0, err
    code, _, err = run_cli(
        ["reproduce", "--out", tmp_path / "rep", "--t1", "0.5", "--quiet", "--cases", "example2"],
        capsys,
    )
    assert code == 0, err
    with (
        xr.open_dataset(tmp_path / "run" / "trajectory.nc") as a,
        xr.open_dataset(tmp_path / "rep" / "example2" / "trajectory.nc") as b,
    ):
        for var in ("x", "xi", "k", "zeta", "theta_hat", "u"):
            np.testing.assert_allclose(a[var].values, b[var].values, rtol=0, atol=1e-9)


def test_third_order_ring_reaches_consensus():
    sc = scenario_from_dict(scenario_document("third_order", t1=2.0), source="third_order")
    assert (sc.network.n, sc.network.m) == (4, 3) and sc.network.topology.case == "C1"
    r = sc.simulate()
    assert r.complete and np.all(np.isfinite(r.x))
    # The outputs draw together: the spread shrinks from 2 to well below a third of it.
    assert r.spread[0] == pytest.approx(2.0)
    assert r.spread[-1] < r.spread[0] / 3


def test_leader_and_followers_reach_the_leaders_gamma():
    sc = scenario_from_dict(scenario_document("leader_star", t1=5.0), source="leader_star")
    topo = sc.network.topology
    assert topo.roots == (1,) and topo.case == "C2" and sc.network.m == 1
    r = sc.simulate()
    assert r.complete
    gamma = 1.0
    np.testing.assert_allclose(r.gammas, gamma)
    # Every follower, whatever the sign of its control gain, ends near the leader's gamma.
    assert r.spread[0] == pytest.approx(3.5)
    assert r.spread[-1] < 0.15
    assert np.abs(r.y[-1] - gamma).max() < 0.15


def test_random_network_draws_together_towards_the_leader():
    """The leader (the root of the random graph) holds gamma = 0.5 and the thirty outputs draw
    together towards it."""
    sc = scenario_from_dict(scenario_document("random_network", t1=5.0), source="random")
    topo = sc.network.topology
    assert topo.n == 30 and topo.case == "C2" and len(topo.roots) == 1
    r = sc.simulate()
    assert r.complete
    (root,) = topo.roots
    assert r.gammas[root - 1] == 0.5
    assert r.spread[-1] < r.spread[0] / 2.5
    y = r.y
    assert np.median(np.abs(y[-1] - 0.5)) < 0.8 * np.median(np.abs(y[0] - 0.5))
    assert abs(y[-1, root - 1] - 0.5) < 0.05
