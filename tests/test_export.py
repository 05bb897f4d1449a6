"""Tests of the complete dataset (mascot._result, _ensemble_result), its netCDF round trip,
`mascot export` (mascot._export) to CSV and `.mat`, and the peak annotation of the figures."""

from __future__ import annotations

import csv
import json

import jax.numpy as jnp
import numpy as np
import pytest
import scipy.io

import mascot
from mascot._cli import main
from mascot._export import export_results
from mascot._figures import figures_for
from mascot._plot import plot_controls

T1 = 0.4  # long enough for Example 1 S2's largest rudder command, between output times

NEW_VARIABLES = {
    "y": ("time", "agent"),
    "xi_1": ("time", "agent"),
    "adjacency": ("agent", "neighbour"),
    "g": ("agent", "step"),
    "theta": ("agent", "parameter"),
    "gamma_i": ("agent",),
    "gamma_root": (),
    "peak_abs_u": ("agent",),
    "peak_abs_x": ("agent", "step"),
    "theta_hat": ("time", "agent", "step", "entry"),
}


@pytest.fixture(scope="module")
def run():
    """Example 1 S2 (case C2, Norrbin vessels) over a short horizon."""
    scenario = mascot.paper_scenario("example1_s2", t1=T1)
    result = scenario.simulate()
    ds = result.to_xarray(scenario=scenario)
    ds.attrs["scenario"] = scenario.to_toml()
    return scenario, result, ds


@pytest.fixture(scope="module")
def folder(run, tmp_path_factory):
    scenario, result, ds = run
    out = tmp_path_factory.mktemp("results") / "example1_s2"
    mascot.write_results(
        out, dataset=ds, metrics=mascot.metrics(result), scenario_text=scenario.to_toml()
    )
    return out


def test_dataset_is_complete(run):
    scenario, result, ds = run
    for name, dims in NEW_VARIABLES.items():
        assert ds[name].dims == dims, name
        assert ds[name].attrs["long_name"], name
    assert all("long_name" in ds[v].attrs for v in ds.variables)
    np.testing.assert_array_equal(ds["y"].values, result.x[..., 0])
    np.testing.assert_array_equal(ds["xi_1"].values, ds["xi"].sel(step=1).values)
    topo = scenario.network.topology
    np.testing.assert_array_equal(ds["adjacency"].values, topo.adjacency)  # row = receiver
    assert ds["adjacency"].sel(agent=2, neighbour=1) == 1.0  # 1 -> 2: agent 2 hears agent 1
    assert ds["neighbour"].values.tolist() == [1, 2, 3, 4, 5]
    for i, agent in enumerate(scenario.network.agents):
        np.testing.assert_array_equal(ds["g"].values[i], np.asarray(agent.gains))
        np.testing.assert_array_equal(ds["theta"].values[i, : agent.dim], np.asarray(agent.theta))
    m = mascot.metrics(result)
    np.testing.assert_array_equal(ds["peak_abs_u"].values, m.peak_abs_u)
    np.testing.assert_array_equal(ds["peak_abs_x"].values, m.peak_abs_x)
    # the peak over every step is far above what the output grid shows
    assert float(ds["peak_abs_u"].max()) > 10 * float(np.abs(ds["u"]).max())
    assert float(ds["gamma_root"]) == m.gamma_root
    np.testing.assert_array_equal(ds["gamma_i"].values, m.gamma_i)
    assert ds.attrs["case"] == "C2" and ds.attrs["root"] == 1


def test_cf_metadata(run):
    _, _, ds = run
    assert ds.attrs["Conventions"] == "CF-1.10"
    assert ds.attrs["title"] == "Example 1, S2"
    assert ds.attrs["source"].startswith("mascot ")
    assert "mascot" in ds.attrs["history"]
    assert ds["time"].attrs["units"] == "s"
    assert ds["adjacency"].attrs["units"] == "1"
    for name in ("y", "xi_1", "spread", "gamma_root"):
        assert ds[name].attrs["units"] == "rad", name
    assert ds["u"].attrs["units"] == "rad" and ds["peak_abs_u"].attrs["units"] == "rad"
    assert list(ds["x"].attrs["step_units"]) == ["rad", "rad/s"]
    assert "units" not in ds["x"].attrs  # two steps, two units
    assert list(ds["x"].attrs["step_labels"]) == ["course ϑ_i", "yaw rate ϑ'_i"]
    assert "units" not in ds["k"].attrs and "units" not in ds["g"].attrs  # unknown: left out


def test_units_unknown_without_scenario():
    net = _sine_network(mascot.Topology.ring(3))
    result = mascot.simulate(net, 1.0, np.array([[0.5], [-0.5], [1.0]]), ts=np.linspace(0, 1, 6))
    ds = result.to_xarray()
    assert "units" not in ds["u"].attrs and "units" not in ds["y"].attrs
    assert "gamma_root" not in ds and "root" not in ds.attrs and ds.attrs["case"] == "C1"
    assert ds.attrs["Conventions"] == "CF-1.10"


def test_netcdf_round_trip(run, folder):
    _, _, ds = run
    back, metrics = mascot.read_results(folder)
    for name in list(NEW_VARIABLES) + ["u", "x", "spread"]:
        np.testing.assert_array_equal(back[name].values, ds[name].values, err_msg=name)
        assert back[name].dims == ds[name].dims
        for key, value in ds[name].attrs.items():
            got = back[name].attrs[key]
            if isinstance(value, list):
                assert list(got) == value, (name, key)
            else:
                assert got == value, (name, key)
    for coord in ("neighbour", "parameter", "entry"):
        np.testing.assert_array_equal(back[coord].values, ds[coord].values)
    for key in ("Conventions", "title", "source", "history", "case", "root"):
        assert back.attrs[key] == ds.attrs[key], key
    assert metrics["peak_abs_u_max"] == float(ds["peak_abs_u"].max())


def test_controls_annotation_equals_metrics(run, folder):
    _, result, ds = run
    peak = mascot.metrics(result).peak_abs_u_max
    _, metrics = mascot.read_results(folder)
    assert metrics["peak_abs_u_max"] == peak
    ax = plot_controls(ds).axes[0]
    (text,) = [t for t in ax.texts if t.get_gid() == "peak_abs_u"]
    shown = float(text.get_text().split(": ")[1].split(" ")[0])
    assert shown == pytest.approx(peak, rel=5e-4)
    assert f"{peak:.4g} (agent {int(np.argmax(ds['peak_abs_u'].values)) + 1}" in text.get_text()
    assert "between output times" in text.get_text()
    assert ax.get_yscale() == "linear"
    assert ax.get_title() == r"Example 1, S2: rudder angle $\psi_i$"
    topo = mascot.paper_scenario("example1_s2").network.topology
    figs = figures_for(ds, n=5, edges=topo.edges(), roots=topo.roots)
    x1 = figs["x1"].axes[0]
    assert x1.get_title() == r"Example 1, S2: course $\vartheta_i$"
    assert x1.get_ylabel() == r"course $\vartheta_i$ (rad)"
    (gamma,) = [line for line in x1.get_lines() if line.get_gid() == "gamma_root"]
    assert gamma.get_ydata()[0] == float(ds["gamma_root"])
    assert [line.get_label() for line in x1.get_lines() if line.get_gid() == "root"] == [
        "agent 1 (root)"
    ]


def _read_csv(path):
    with open(path, newline="", encoding="utf-8") as handle:
        rows = list(csv.reader(handle))
    return rows[0], rows[1:]


def test_csv_export(run, folder):
    _, _, ds = run
    written = export_results(folder, "csv")
    target = folder / "export"
    assert all(p.parent == target for p in written)
    header, rows = _read_csv(target / "u.csv")
    assert header == ["time"] + [f"agent_{i}" for i in range(1, 6)]
    np.testing.assert_array_equal(np.array(rows, dtype=float)[:, 0], ds["time"].values)
    np.testing.assert_array_equal(np.array(rows, dtype=float)[:, 1:], ds["u"].values)
    header, rows = _read_csv(target / "x_step2.csv")
    np.testing.assert_array_equal(np.array(rows, dtype=float)[:, 1:], ds["x"].sel(step=2).values)
    header, rows = _read_csv(target / "adjacency.csv")
    assert header == ["agent"] + [f"neighbour_{j}" for j in range(1, 6)]
    np.testing.assert_array_equal(np.array(rows, dtype=float)[:, 1:], ds["adjacency"].values)
    header, rows = _read_csv(target / "theta_hat_step2_entry1.csv")
    np.testing.assert_array_equal(
        np.array(rows, dtype=float)[:, 1:], ds["theta_hat"].sel(step=2, entry=1).values
    )
    header, rows = _read_csv(target / "gamma_root.csv")
    assert header == ["gamma_root"] and float(rows[0][0]) == float(ds["gamma_root"])
    header, rows = _read_csv(target / "peak_abs_u.csv")
    np.testing.assert_array_equal(np.array(rows, dtype=float)[:, 1], ds["peak_abs_u"].values)
    header, index = _read_csv(target / "variables.csv")
    entries = {row[0]: dict(zip(header, row, strict=True)) for row in index}
    assert set(entries) == {p.name for p in written} - {"variables.csv"}
    assert entries["x_step2.csv"]["units"] == "rad/s"
    assert entries["u.csv"]["units"] == "rad"
    assert json.loads(entries["x_step2.csv"]["selection"]) == {"step": "2"}
    assert not list(target.glob(".*"))  # no temporary file left


def test_mat_export(run, folder, tmp_path):
    _, _, ds = run
    (path,) = export_results(folder, "mat", out=tmp_path / "mat")
    assert path == tmp_path / "mat" / "example1_s2.mat"
    mat = scipy.io.loadmat(path, simplify_cells=True)
    for name in list(ds.data_vars) + list(ds.coords):
        np.testing.assert_array_equal(np.squeeze(mat[name]), np.squeeze(ds[name].values), name)
        dims, got = ",".join(ds[name].dims), mat["dims"][name]
        assert got == dims if dims else np.size(got) == 0, name  # a scalar: an empty char
    assert mat["units"]["u"] == "rad" and mat["units"]["x"] == "rad,rad/s"
    assert mat["attributes"]["title"] == "Example 1, S2"
    assert mat["metrics"]["peak_abs_u_max"] == float(ds["peak_abs_u"].max())
    assert mat["metrics"]["case"] == "C2"
    np.testing.assert_array_equal(mat["metrics"]["peak_abs_x"], ds["peak_abs_x"].values)


def test_export_command(folder, tmp_path, capsys):
    assert main(["export", str(folder), "--format", "mat", "--out", str(tmp_path / "e")]) == 0
    assert (tmp_path / "e" / "example1_s2.mat").is_file()
    assert "written to" in capsys.readouterr().err
    empty = tmp_path / "not_results"
    empty.mkdir()
    assert main(["export", str(empty), "--format", "csv"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("mascot: error: ") and "results folder" in err[0]
    assert list(empty.iterdir()) == []  # nothing written


def _sine_network(topology):
    reg = mascot.FunctionRegressor([lambda x: jnp.sin(x[:1])], dim=1)
    agents = [mascot.Agent(reg, gains=[(-1.0) ** i], theta=[0.4 * i]) for i in range(1, 4)]
    return mascot.Network(
        topology,
        agents,
        mascot.BacksteppingDesign(2.0, 0.5, 1.0),
        mascot.ReferenceGenerator([1.0]),
    )


def test_ensemble_records_every_members_draws(tmp_path):
    x0 = np.array([[[0.5], [-0.5], [1.0]], [[0.2], [0.9], [-0.8]]])
    xi0 = x0 + 0.1
    ens = mascot.simulate_ensemble(
        _sine_network(mascot.Topology.path(3)), 1.0, x0, xi0=xi0, ts=np.linspace(0, 1, 6)
    )
    ds = ens.to_xarray()
    assert ds["xi0"].dims == ("member", "agent", "step")
    np.testing.assert_array_equal(ds["xi0"].values, xi0)
    assert ds["gamma_root"].dims == ("member",)
    expected = [float(r.gammas[0]) for r in ens.members]  # the root is agent 1
    np.testing.assert_array_equal(ds["gamma_root"].values, expected)
    assert ds["peak_abs_u"].dims == ("member", "agent")
    np.testing.assert_array_equal(ds["peak_abs_u_max"].values, ens.peak_abs_u)
    assert ds.attrs["Conventions"] == "CF-1.10" and ds.attrs["root"] == 1
    mascot.write_results(tmp_path / "ens", dataset=ds, metrics=ens.summary(), scenario_text="")
    back, _ = mascot.read_results(tmp_path / "ens")
    for name in ("xi0", "gamma_root", "x0", "peak_abs_u"):
        np.testing.assert_array_equal(back[name].values, ds[name].values, err_msg=name)
    export_results(tmp_path / "ens", "csv")
    header, rows = _read_csv(tmp_path / "ens" / "export" / "u.csv")
    assert header == ["member", "time", "agent_1", "agent_2", "agent_3"]
    values = np.array(rows, dtype=float)
    np.testing.assert_array_equal(values[:, 2:], ds["u"].values.reshape(-1, 3))
    (mat,) = export_results(tmp_path / "ens", "mat")
    loaded = scipy.io.loadmat(mat, simplify_cells=True)
    np.testing.assert_array_equal(loaded["xi0"], np.squeeze(xi0))
