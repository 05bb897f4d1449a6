"""`mascot check`, `mascot init` and `mascot run` on scenario files: exit codes, what is written
(and what is not), divergence, reproducibility."""

import tomllib

import numpy as np
import pytest
import xarray as xr
from helpers import SCENARIOS, run_cli

import mascot
from mascot._scenario._templates import example_names, example_text

# The template `mascot init` writes.
QUICK = example_text("custom")


def write(tmp_path, text, name="scenario.toml"):
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


# -- check ------------------------------------------------------------------------------------


@pytest.mark.parametrize("name", sorted(p.stem for p in SCENARIOS.glob("*.toml")))
def test_check_shipped_scenarios(name, capsys):
    code, out, err = run_cli(["check", SCENARIOS / f"{name}.toml"], capsys)
    assert code == 0, out + err
    for needle in (
        "agents       n = ",
        "order m = ",
        "dim(theta) = ",
        "roots (hear nobody):",
        "directed spanning tree: yes",
        "lambda       s",
        "gamma_i      1: ",
        "ODE states   ",
        "[ok]   Assumption 1",
        "[ok]   Theorem 1 (spanning tree)",
        "[ok]   eq. (2) (roots of the lambda polynomial)",
        "result: all assumptions hold",
    ):
        assert needle in out, (needle, out)
    assert err == ""


def test_check_names_the_failing_assumptions(tmp_path, capsys):
    text = (SCENARIOS / "leader_star.toml").read_text(encoding="utf-8")
    text = text.replace('generator = "star"', "edges = [[1, 2], [1, 3], [4, 5]]\n# star")
    text = text.replace("centre = 1", "").replace("lambda = [1.0]", "lambda = [-1.0]")
    text = text.replace('gains = ["(-1)**i*(0.8 + 0.1*i)"]', 'gains = ["i - 3"]')
    code, out, err = run_cli(["check", write(tmp_path, text)], capsys)
    assert code == 1, out + err
    assert "[FAIL] Assumption 1: agents.gains[0]: g_1 = 'i - 3' is 0 for agent 3" in out
    assert "[FAIL] Theorem 1 (spanning tree): graph:" in out
    assert "root 1 does not reach agents 4, 5" in out
    assert "[FAIL] eq. (2) (roots of the lambda polynomial): design.lambda:" in out
    assert "s - 1: roots 1" in out
    assert "result: 3 failed" in out
    # mascot run refuses the same file as invalid input, naming the first failure.
    code, out, err = run_cli(["run", tmp_path / "scenario.toml", "--out", tmp_path / "o"], capsys)
    assert code == 2 and "Assumption 1" in err and not (tmp_path / "o").exists()


def test_check_of_a_missing_file(tmp_path, capsys):
    code, out, err = run_cli(["check", tmp_path / "nope.toml"], capsys)
    assert code == 2 and "cannot read" in err and len(err.splitlines()) == 1


# -- init -------------------------------------------------------------------------------------


@pytest.mark.parametrize("name", example_names())
def test_init_writes_a_scenario_that_checks(name, tmp_path, capsys):
    target = tmp_path / "mine.toml"
    code, out, err = run_cli(["init", "--example", name, target], capsys)
    assert code == 0 and target.read_text(encoding="utf-8") == example_text(name)
    assert "mascot check" in err
    code, out, err = run_cli(["check", target], capsys)
    assert code == 0, out + err


def test_init_default_is_the_commented_template(tmp_path, capsys):
    target = tmp_path / "net.toml"
    assert run_cli(["init", target], capsys)[0] == 0
    text = target.read_text(encoding="utf-8")
    assert text == example_text("custom")
    assert sum(line.startswith("#") for line in text.splitlines()) > 10
    doc = tomllib.loads(text)
    for key in ("t1", "graph", "agents", "design", "initial"):
        assert key in doc
    assert "phi" in doc["agents"] and "kind" not in doc["agents"]


def test_init_refuses_to_overwrite(tmp_path, capsys):
    target = write(tmp_path, "keep me", "net.toml")
    code, out, err = run_cli(["init", target], capsys)
    assert code == 2 and "exists" in err and "--force" in err and len(err.splitlines()) == 1
    assert target.read_text() == "keep me"
    assert run_cli(["init", "--force", "--example", "example2", target], capsys)[0] == 0
    assert target.read_text(encoding="utf-8") == example_text("example2")
    code, out, err = run_cli(["init", "--example", "nope", tmp_path / "x.toml"], capsys)
    assert code == 2 and "unknown example 'nope'" in err and not (tmp_path / "x.toml").exists()
    code, out, err = run_cli(["init", tmp_path / "missing" / "x.toml"], capsys)
    assert code == 2 and "does not exist" in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["net.toml"]


# -- run --------------------------------------------------------------------------------------


def test_run_init_template_twice(tmp_path, capsys, monkeypatch):
    """`mascot init` of the default template, then `mascot run` of it twice (one test, so the
    model compiles once): the outputs record the version and the scenario, the two runs are
    bit-identical, and a non-empty --out is refused unless --force."""
    path = tmp_path / "scenario.toml"
    assert run_cli(["init", path], capsys)[0] == 0
    outs = [tmp_path / "run0", tmp_path / "run1"]
    for out in outs:
        code, _, err = run_cli(["run", path, "--out", out, "--quiet"], capsys)
        assert code == 0, err

    # Every output records the mascot version and the scenario it came from.
    out = outs[0]
    ds, metrics = mascot.read_results(out)
    assert ds.attrs["mascot_version"] == mascot.__version__
    assert metrics["mascot_version"] == mascot.__version__
    assert ds.attrs["complete"] == 1 and metrics["complete"] is True
    written = (out / "scenario.toml").read_text(encoding="utf-8")
    assert ds.attrs["scenario"] == written
    back = mascot.scenario_from_text(written, source="back")
    assert back.name == "my_network" and back.t1 == 10.0
    # Every draw is replaced by its value.
    doc = tomllib.loads(written)
    np.testing.assert_array_equal(doc["initial"]["x0"], ds["x"].isel(time=0).values)
    assert metrics["random_initial_values"]["x0"] == doc["initial"]["x0"]
    # The template's four agents reach consensus (a ring, case C1).
    assert ds["spread"].values[-1] < 0.2 * ds["spread"].values[0]

    # The same file and seed give bit-identical trajectories.
    with (
        xr.open_dataset(outs[0] / "trajectory.nc") as da,
        xr.open_dataset(outs[1] / "trajectory.nc") as db,
    ):
        assert set(da.data_vars) == set(db.data_vars)
        for name in da.data_vars:
            np.testing.assert_array_equal(da[name].values, db[name].values, err_msg=name)
        np.testing.assert_array_equal(da["time"].values, db["time"].values)

    # A non-empty --out is refused and left untouched; --force replaces it.
    before = sorted(p.name for p in out.iterdir())
    stamp = (out / "trajectory.nc").stat().st_mtime_ns
    code, stdout, err = run_cli(["run", path, "--out", out, "--quiet"], capsys)
    assert code == 2 and "not empty" in err and "--force" in err
    assert sorted(p.name for p in out.iterdir()) == before
    assert (out / "trajectory.nc").stat().st_mtime_ns == stamp
    (out / "extra.txt").write_text("old")
    code, _, err = run_cli(["run", path, "--out", out, "--quiet", "--force"], capsys)
    assert code == 0, err
    assert not (out / "extra.txt").exists() and sorted(p.name for p in out.iterdir()) == before

    # Ctrl-C while the results are written leaves the previous results complete.
    stamp = (out / "trajectory.nc").stat().st_mtime_ns

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr("mascot._io._write_dataset", interrupted)
    code, _, err = run_cli(["run", path, "--out", out, "--quiet", "--force"], capsys)
    assert code == 130 and "interrupted" in err
    assert sorted(p.name for p in out.iterdir()) == before
    assert (out / "trajectory.nc").stat().st_mtime_ns == stamp
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".")] == []


def test_ctrl_c_during_the_simulation_writes_nothing(tmp_path, capsys, monkeypatch):
    def interrupted(self, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(mascot.Scenario, "simulate", interrupted)
    out = tmp_path / "out"
    code, _, err = run_cli(["run", write(tmp_path, QUICK), "--out", out, "--quiet"], capsys)
    assert code == 130 and "interrupted" in err and "Traceback" not in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["scenario.toml"]


def test_a_run_stopped_by_max_steps_keeps_partial_results(tmp_path, capsys):
    text = QUICK.replace("atol = 1e-10\n", "atol = 1e-10\nmax_steps = 60\n")
    assert text != QUICK
    out = tmp_path / "out"
    code, stdout, err = run_cli(["run", write(tmp_path, text), "--out", out, "--quiet"], capsys)
    assert code == 3, err
    line = err.strip().splitlines()[-1]
    assert "simulation stopped at t = " in line and "reached the maximum number of steps" in line
    assert "at agent " in line and ", signal " in line  # where: time, agent and signal
    assert "Traceback" not in err
    ds, metrics = mascot.read_results(out)
    assert metrics["complete"] is False and ds.attrs["complete"] == 0
    assert 0 < ds.attrs["diverged_at_time"] < 10.0
    assert 0 < ds.sizes["time"] < 201 and np.all(np.isfinite(ds["x"].values))
    assert ds["time"].values[-1] <= ds.attrs["diverged_at_time"]
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".")] == []


def test_a_run_that_fails_at_t0_still_writes_what_it_knows(tmp_path, capsys):
    # log(x1 - 5) is NaN at every initial state the file draws: the run fails before its first
    # output time, so there is no trajectory, but the metrics and the scenario are written
    text = QUICK.replace('phi = [["sin(x1)", 0]', 'phi = [["log(x1 - 5)", 0]')
    assert text != QUICK
    out = tmp_path / "out"
    code, _, err = run_cli(["run", write(tmp_path, text), "--out", out, "--quiet"], capsys)
    assert code == 3, err
    assert "non-finite" in err and "Traceback" not in err
    ds, metrics = mascot.read_results(out)
    assert metrics["complete"] is False and metrics["final_spread"] is None
    assert ds.sizes["time"] == 0 and ds.attrs["complete"] == 0
    assert (out / "scenario.toml").read_text(encoding="utf-8") == ds.attrs["scenario"]
