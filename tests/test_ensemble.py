"""Ensembles: one vectorised call gives every member the trajectory a single run would, its own
success flag and metrics; `mascot ensemble` writes one netCDF with a member dimension."""

import json

import jax.numpy as jnp
import numpy as np
import pytest
from helpers import run_cli

import mascot
from mascot._scenario._templates import example_text

SOLVER = mascot.RosenbrockW(rtol=1e-7, atol=1e-10)


def smooth(x):
    return jnp.stack([jnp.log(1.0 + x[0] ** 2), x[0]])


def only_above_minus_10(x):
    return jnp.stack([jnp.log(10.0 + x[0]), x[0]])


def agent(i, gain=1.0, phi=smooth):
    reg = mascot.FunctionRegressor([phi], dim=2)
    return mascot.Agent(reg, gains=[gain * (-1) ** i], theta=[0.3, -0.2 * i])


def network(gain=1.0, root_gamma=None, phi=smooth):
    topo = mascot.Topology.star(3) if root_gamma is not None else mascot.Topology.ring(3)
    return mascot.Network(
        topo,
        [agent(i, gain, phi) for i in range(1, 4)],
        mascot.BacksteppingDesign(2.0, 0.5, 1.0),
        mascot.ReferenceGenerator([1.0], root_gamma=root_gamma),
    )


X0 = np.array([[[0.5], [-0.5], [1.0]], [[0.2], [0.9], [-0.8]], [[-1.0], [0.0], [1.5]]])
TS = np.linspace(0.0, 6.0, 31)


@pytest.fixture(scope="module")
def ensemble():
    return mascot.simulate_ensemble(network(), 6.0, X0, ts=TS, solver=SOLVER)


def test_every_member_is_the_single_run_of_its_initial_values(ensemble):
    assert ensemble.size == 3 and ensemble.complete.all()
    for b in range(3):
        single = mascot.simulate(network(), 6.0, X0[b], ts=TS, solver=SOLVER)
        member = ensemble.members[b]
        np.testing.assert_allclose(member.x, single.x, rtol=0, atol=1e-9)
        assert member.stats["accepted_steps"] == single.stats["accepted_steps"]
        # the vectorised program and the single one are compiled separately, and XLA may
        # associate their sums differently: |u| (gains in the hundreds) carries that rounding
        np.testing.assert_allclose(member.peak_u, single.peak_u, rtol=1e-8)


def recorded_batches(monkeypatch, compact_min=None):
    """Record the size of every batch the workers advance (rounds of 4 steps)."""
    import mascot._ensemble_pool as pool_mod

    sizes = []
    advance = pool_mod._advance_all

    def recording(closed, solver, groups, state, *args):
        sizes.append(int(state.t.shape[0]))
        return advance(closed, solver, groups, state, *args)

    monkeypatch.setattr(pool_mod, "FIRST_ROUND_STEPS", 4)
    monkeypatch.setattr(pool_mod, "_advance_all", recording)
    if compact_min is not None:
        monkeypatch.setattr(pool_mod, "COMPACT_MIN", compact_min)
    return sizes


def assert_single_runs(ens, x0):
    for b in range(len(x0)):
        single = mascot.simulate(network(), 6.0, x0[b], ts=TS, solver=SOLVER)
        np.testing.assert_allclose(ens.members[b].x, single.x, rtol=0, atol=1e-9)
        assert ens.members[b].stats["steps"] == single.stats["steps"]


def test_a_finished_member_leaves_its_slot_to_a_waiting_one(monkeypatch):
    # 4 members in a batch of 2: the first two start near consensus (few steps) and hand their
    # slots to members 3 and 4, which start later and still each give their single run
    sizes = recorded_batches(monkeypatch)
    x0 = np.concatenate([X0[:2] * 1e-3, X0[:2] * 2.0])
    ens = mascot.simulate_ensemble(network(), 6.0, x0, ts=TS, solver=SOLVER, batch=2, workers=1)
    assert set(sizes) == {2}
    # the slow members are not in the first rounds, so the batch ran more rounds than it would
    # have with all four from the start; every member is complete
    assert ens.complete.all()
    assert_single_runs(ens, x0)


def test_once_the_queue_is_empty_the_running_members_go_on_in_a_smaller_batch(monkeypatch):
    sizes = recorded_batches(monkeypatch, compact_min=8)
    x0 = np.concatenate([np.tile(X0[:2] * 1e-3, (3, 1, 1)), X0[:2] * 2.0])  # 6 quick, 2 slow
    ens = mascot.simulate_ensemble(network(), 6.0, x0, ts=TS, solver=SOLVER, batch=8, workers=1)
    assert sizes[0] == 8 and sizes[-1] == 2 and set(sizes) == {8, 2}
    assert_single_runs(ens, x0)


def test_two_workers_give_every_member_its_single_run(monkeypatch):
    seen = []
    sizes = recorded_batches(monkeypatch)
    ens = mascot.simulate_ensemble(
        network(),
        6.0,
        X0,
        ts=TS,
        solver=SOLVER,
        workers=2,
        progress=lambda t, t1: seen.append((t, t1)),
    )
    # 3 members on 2 workers: batches of 2, the second topped up with a member that does not run
    assert set(sizes) == {2}
    assert_single_runs(ens, X0)
    times = [t for t, _ in seen]
    assert times[0] == 0.0 and times[-1] == pytest.approx(6.0) and times == sorted(times)


def test_switching_members_move_between_batches_of_each_kind(monkeypatch):
    # AutoSwitch: batches take explicit or implicit steps; members that switch move between
    # them (and workers change kind) and each member is still its single run
    kinds = []
    import mascot._ensemble_pool as pool_mod

    advance = pool_mod._advance_all

    def recording(closed, solver, groups, state, t_end, limit, kind):
        kinds.append(kind)
        return advance(closed, solver, groups, state, t_end, limit, kind)

    monkeypatch.setattr(pool_mod, "FIRST_ROUND_STEPS", 4)
    monkeypatch.setattr(pool_mod, "_advance_all", recording)
    solver = mascot.AutoSwitch(stiff=SOLVER)
    x0 = np.concatenate([X0, X0 * 2.0])
    ens = mascot.simulate_ensemble(network(), 6.0, x0, ts=TS, solver=solver, batch=2, workers=2)
    assert set(kinds) == {"explicit", "implicit"}
    assert ens.complete.all()
    assert max(r.stats["switches"] for r in ens.members) >= 1
    for b in range(len(x0)):
        single = mascot.simulate(network(), 6.0, x0[b], ts=TS, solver=solver)
        np.testing.assert_allclose(ens.members[b].x, single.x, rtol=0, atol=1e-9)
        assert ens.members[b].stats["steps"] == single.stats["steps"]
        assert ens.members[b].stats["switches"] == single.stats["switches"]


def test_a_workers_error_is_raised_and_stops_the_others(monkeypatch):
    import threading

    import mascot._ensemble_pool as pool_mod

    calls = []

    def failing(*args):
        calls.append(threading.current_thread().name)
        if len(calls) == 3:
            raise RuntimeError("boom in round 3")
        return pool_mod.advance_members(*args)

    monkeypatch.setattr(pool_mod, "FIRST_ROUND_STEPS", 4)
    monkeypatch.setattr(pool_mod, "_advance_all", failing)
    with pytest.raises(RuntimeError, match="boom in round 3"):
        mascot.simulate_ensemble(network(), 6.0, X0, ts=TS, solver=SOLVER, batch=1, workers=2)
    assert not [t for t in threading.enumerate() if t.name.startswith("mascot-ensemble")]


def test_members_differing_in_parameters():
    nets = [network(gain) for gain in (0.5, 1.0, 2.0)]
    ens = mascot.simulate_ensemble(nets, 6.0, X0[0], ts=TS, solver=SOLVER)
    for b, net in enumerate(nets):
        single = mascot.simulate(net, 6.0, X0[0], ts=TS, solver=SOLVER)
        np.testing.assert_allclose(ens.members[b].x, single.x, rtol=0, atol=1e-9)
    assert not np.allclose(ens.members[0].x, ens.members[2].x)


def test_root_gamma_follows_each_members_initial_output():
    # without a given root gamma, the root's gamma is its own initial output: per member
    ens = mascot.simulate_ensemble(network(root_gamma=None), 2.0, X0, ts=TS[:11], solver=SOLVER)
    star = mascot.simulate_ensemble(
        [network(root_gamma=0.25)] * 2, 2.0, X0[:2], ts=TS[:11], solver=SOLVER
    )
    assert [float(r.gammas[0]) for r in star.members] == [0.25, 0.25]
    assert ens.complete.all()


def test_a_diverging_member_is_flagged_while_the_others_complete():
    x0 = X0.copy()
    x0[1, 0, 0] = -12.0  # log(10 + x1) is NaN at t0 for member 2 only
    ens = mascot.simulate_ensemble(network(phi=only_above_minus_10), 6.0, x0, ts=TS, solver=SOLVER)
    assert ens.complete.tolist() == [True, False, True]
    assert "non-finite" in ens.members[1].message
    summary = ens.summary()
    assert summary["completed"] == 2 and summary["success_rate"] == pytest.approx(2 / 3)
    assert summary["failed"][0]["member"] == 2
    ds = ens.to_xarray()
    assert ds["complete"].values.tolist() == [1, 0, 1]
    assert np.all(np.isnan(ds["x"].values[1]))


def test_summary_and_dataset_agree_with_the_members(ensemble):
    summary = ensemble.summary()
    finals = np.array([r.spread[-1] for r in ensemble.members])
    assert summary["final_spread"]["q50"] == pytest.approx(np.median(finals))
    assert summary["final_spread"]["q95"] == pytest.approx(np.quantile(finals, 0.95))
    peaks = np.array([r.peak_u.max() for r in ensemble.members])
    assert summary["peak_abs_u"]["q05"] == pytest.approx(np.quantile(peaks, 0.05))
    ds = ensemble.to_xarray()
    assert ds["x"].dims == ("member", "time", "agent", "step")
    assert ds["u"].dims == ("member", "time", "agent")
    assert ds["member"].values.tolist() == [1, 2, 3]
    np.testing.assert_array_equal(ds["x"].values[2], ensemble.members[2].x)
    np.testing.assert_array_equal(ds["x0"].values, X0)


def test_dataset_holds_each_members_own_dataset():
    x0 = X0.copy()
    x0[1, 0, 0] = -12.0  # member 2 stops at t0: its signals are NaN on the whole grid
    ens = mascot.simulate_ensemble(network(phi=only_above_minus_10), 6.0, x0, ts=TS, solver=SOLVER)
    ds = ens.to_xarray()
    assert ds.sizes["time"] == TS.size
    for b, member in enumerate(ens.members):
        own = member.to_xarray()
        reached = own.sizes["time"]
        for name, var in own.data_vars.items():
            got = ds[name].values[b]
            assert ds[name].dims == ("member",) + var.dims, name
            if "time" not in var.dims:  # the graph, the plant data, the peaks: not padded
                np.testing.assert_array_equal(got, var.values, err_msg=f"{name}, member {b}")
                assert ds[name].attrs["long_name"] == var.attrs["long_name"]
                continue
            np.testing.assert_array_equal(got[:reached], var.values, err_msg=f"{name}, member {b}")
            assert np.all(np.isnan(got[reached:])), (name, b)
            assert ds[name].attrs["long_name"] == var.attrs["long_name"]
        if member.complete:
            assert reached == TS.size
    assert ens.members[1].ts.size < TS.size  # the padding was exercised


def test_bad_ensemble_input_is_named():
    for name, bad in (("batch", 0), ("workers", 1.5), ("batch", True), ("batch", None)):
        with pytest.raises(mascot.MascotError, match=f"{name} must be an integer >= 1, got {bad}"):
            mascot.simulate_ensemble(network(), 1.0, X0, **{name: bad})
    with pytest.raises(mascot.MascotError, match=r"x0 must have shape \(3, 3, 1\)"):
        mascot.simulate_ensemble(network(), 1.0, np.zeros((3, 2, 1)), members=3)
    with pytest.raises(mascot.MascotError, match="member 2"):
        bad = X0.copy()
        bad[1, 0, 0] = np.inf
        mascot.simulate_ensemble(network(), 1.0, bad)
    other = mascot.Network(
        mascot.Topology.path(3),
        [agent(i) for i in range(1, 4)],
        mascot.BacksteppingDesign(2.0, 0.5, 1.0),
        mascot.ReferenceGenerator([1.0]),
    )
    with pytest.raises(mascot.MascotError, match=r"network\[1\] \(member 2\) differs"):
        mascot.simulate_ensemble([network(), other], 1.0, X0[0])


# -- the command line ---------------------------------------------------------------------------


def scenario_file(tmp_path, *, fixed=False):
    text = example_text("custom").replace("t1 = 10.0", "t1 = 2.0")
    if fixed:
        text = text.replace(
            "x0 = { uniform = [[-1.0, 1.0], [-0.5, 0.5]] }",
            "x0 = [[0.1, 0.0], [0.2, 0.0], [0.3, 0.0], [0.4, 0.0]]",
        )
    path = tmp_path / "net.toml"
    path.write_text(text, encoding="utf-8")
    return path


def test_member_draws_depend_on_seed_and_member_only(tmp_path):
    path = scenario_file(tmp_path)
    _, a, _ = mascot.scenario_members(path, members=4, seed=3)
    _, b, _ = mascot.scenario_members(path, members=6, seed=3)
    _, c, _ = mascot.scenario_members(path, members=4, seed=4)
    np.testing.assert_array_equal(a, b[:4])
    assert not np.allclose(a, c)
    assert np.all((a[..., 0] >= -1) & (a[..., 0] <= 1) & (np.abs(a[..., 1]) <= 0.5))
    assert len({tuple(x.ravel()) for x in a}) == 4


def test_cli_ensemble_writes_one_netcdf_with_members(tmp_path, capsys):
    path, out = scenario_file(tmp_path), tmp_path / "ens"
    argv = ["ensemble", path, "--members", 3, "--seed", 7, "--out", out, "--quiet"]
    code, _, err = run_cli(argv, capsys)
    assert code == 0, err
    assert "3 of 3 members completed" in err
    ds, summary = mascot.read_results(out)
    assert ds.sizes["member"] == 3 and ds["x"].dims == ("member", "time", "agent", "step")
    _, x0s, _ = mascot.scenario_members(path, members=3, seed=7)
    np.testing.assert_array_equal(ds["x0"].values, x0s)
    assert summary["success_rate"] == 1.0 and summary["seed"] == 7
    assert summary["final_spread"]["q50"] == pytest.approx(float(np.median(ds["final_spread"])))
    assert (out / "ensemble_spread.png").stat().st_size > 1000
    assert json.loads((out / "metrics.json").read_text())["members"] == 3
    code, _, err = run_cli(argv, capsys)  # existing results are kept
    assert code == 2 and "--force" in err


def test_cli_ensemble_refuses_a_file_without_random_initial_values(tmp_path, capsys):
    out = tmp_path / "ens"
    argv = ["ensemble", scenario_file(tmp_path, fixed=True), "--members", 2, "--out", out]
    code, _, err = run_cli(argv, capsys)
    assert code == 2 and "initial.x0" in err and "uniform" in err
    assert len(err.strip().splitlines()) == 1 and not out.exists()
    code, _, err = run_cli(
        ["ensemble", scenario_file(tmp_path), "--members", 0, "--out", out], capsys
    )
    assert code == 2 and "--members: must be an integer from 1 to 1,000,000" in err
