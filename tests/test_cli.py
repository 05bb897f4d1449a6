"""`mascot reproduce` and `mascot run` as a user runs them."""

import json
import subprocess
import sys

import numpy as np
import pytest
import xarray as xr

from mascot._cli import main
from mascot._scenario._check import check_scenario


@pytest.fixture(scope="module")
def reproduced(tmp_path_factory):
    out = tmp_path_factory.mktemp("repro") / "results"
    code = main(
        [
            "reproduce",
            "--out",
            str(out),
            "--t1",
            "2",
            "--seed",
            "3",
            "--quiet",
            "--rtol",
            "1e-6",
            "--atol",
            "1e-9",
            "--cases",
            "example2",
            "example1_s2",
            "--settling-band",
            "2%",
            "--report",
        ]
    )
    assert code == 0
    return out


@pytest.mark.parametrize("case", ["example2", "example1_s2"])
def test_reproduce_writes_every_output(reproduced, case):
    d = reproduced / case
    names = {p.name for p in d.iterdir()}
    for f in (
        "trajectory.nc",
        "metrics.json",
        "scenario.toml",
        "x1.png",
        "x2.png",
        "spread.png",
        "controls.png",
        "nussbaum.png",
        "topology.png",
        "states.png",
    ):
        assert f in names, f
    assert not [p for p in reproduced.parent.iterdir() if p.name.startswith(".")]  # no temp dirs
    with xr.open_dataset(d / "trajectory.nc", decode_timedelta=False) as ds:
        assert ds["time"].values[0] == 0.0 and ds["time"].values[-1] == pytest.approx(2.0)
        assert list(ds["agent"].values) == [1, 2, 3, 4, 5]
        assert list(ds["step"].values) == [1, 2]
        for v in ("x", "xi", "z", "k", "zeta"):
            assert ds[v].dims == ("time", "agent", "step"), v
        assert ds["u"].dims == ("time", "agent") and ds["spread"].dims == ("time",)
        assert "mascot_version" in ds.attrs and "[graph]" in ds.attrs["scenario"]
        assert ds.attrs["steps"] > 0 and ds.attrs["rhs_evaluations"] > ds.attrs["steps"]
        spread = ds["spread"].values
        y = ds["x"].sel(step=1).values
        np.testing.assert_allclose(spread, y.max(axis=1) - y.min(axis=1))
    m = json.loads((d / "metrics.json").read_text())
    assert m["t1"] == 2.0 and m["seed"] == 3 and m["complete"] is True
    assert m["final_spread"] < m["initial_spread"]
    assert m["name"] == case and "case_name" not in m
    for key in (
        "settling_time",
        "peak_abs_u",
        "peak_abs_x",
        "final_abs_z",
        "all_finite",
        "solver",
        "wall_time_s",
        "random_initial_values",
    ):
        assert key in m
    if case == "example1_s2":
        assert "root_gamma" in m["random_initial_values"]
        assert m["case"] == "C2" and m["root"] == 1
        assert m["gamma_root"] == m["gamma_i"][0] == m["random_initial_values"]["root_gamma"]
        assert len(m["final_distance_to_gamma_root"]) == 5
    else:
        assert m["case"] == "C1" and m["root"] is None and m["gamma_root"] is None
        assert m["final_distance_to_gamma_root"] is None


def test_scenario_file_reruns_to_the_same_trajectories(reproduced, tmp_path):
    src = reproduced / "example1_s2"
    out = tmp_path / "again"
    assert main(["run", str(src / "scenario.toml"), "--out", str(out), "--quiet"]) == 0
    with xr.open_dataset(src / "trajectory.nc") as a, xr.open_dataset(out / "trajectory.nc") as b:
        np.testing.assert_array_equal(a["x"].values, b["x"].values)
        np.testing.assert_array_equal(a["u"].values, b["u"].values)


def test_existing_results_are_refused_without_force(reproduced, capsys):
    before = sorted(p.name for p in (reproduced / "example2").iterdir())
    code = main(
        [
            "reproduce",
            "--out",
            str(reproduced),
            "--t1",
            "2",
            "--quiet",
            "--rtol",
            "1e-6",
            "--cases",
            "example2",
        ]
    )
    assert code == 2
    err = capsys.readouterr().err
    assert "example2" in err and "--force" in err and "force=True" not in err
    assert err.strip().count("\n") == 0
    assert sorted(p.name for p in (reproduced / "example2").iterdir()) == before


def test_bad_arguments_give_one_line_and_exit_2(tmp_path):
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "mascot._cli",
            "reproduce",
            "--out",
            str(tmp_path / "r"),
            "--t1",
            "-1",
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr
    assert proc.stderr.strip().count("\n") == 0 and "--t1" in proc.stderr
    assert not (tmp_path / "r").exists()


def test_the_command_exits_with_its_code_and_its_whole_output(tmp_path):
    """The ``mascot`` command skips the interpreter's teardown (``os._exit``) after ``main``:
    what it printed to a pipe must still all arrive, and the exit code be ``main``'s."""
    scenario = tmp_path / "s.toml"
    assert main(["init", str(scenario)]) == 0
    proc = subprocess.run(
        [sys.executable, "-m", "mascot._cli", "check", str(scenario)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    report = check_scenario(scenario).text
    assert proc.returncode == 0 and proc.stdout == report and len(report) > 200


def test_reproduce_report_checks_the_roots_gamma(reproduced):
    """`--report` on `reproduce`: each case's folder gets its page; in case C2 the page names
    the root and checks the convergence to its `gamma` with the measured distance."""
    m = json.loads((reproduced / "example1_s2" / "metrics.json").read_text())
    assert m["settling_band"] == pytest.approx(0.02 * m["initial_spread"])
    assert m["settling_band_rule"] == "2% of the initial spread"
    text = (reproduced / "example1_s2" / "report.html").read_text(encoding="utf-8")
    assert "C2: one root (agent hears nobody)" in text and "agent 1" in text
    assert f"converges to the root&#x27;s gamma = {m['gamma_root']:.6g} (case C2)" in text
    worst = max(m["final_distance_to_gamma_root"])
    assert f"max_i |y_i(t_end) - gamma| = {worst:.3g}" in text
    assert text.count("&#10004; pass") + text.count("&#10008; fail") == 3
    c1 = (reproduced / "example2" / "report.html").read_text(encoding="utf-8")
    assert "C1: every agent has a neighbour" in c1 and "root&#x27;s gamma" not in c1
