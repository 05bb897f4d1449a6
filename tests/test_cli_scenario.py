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


# -- run: --t1, --seed, --set, --settling-band, --format ---------------------------------------


@pytest.mark.parametrize(
    "assignment, needle",
    [
        ("design.c", "write KEY=VALUE"),  # malformed: no '='
        ("=3", "write KEY=VALUE"),  # malformed: no key
        ("design..c=3", "is not a key path"),  # malformed key path
        ("design.c=", "no value after '='"),  # malformed: no value
        ("design.c=[1,", "is not a TOML value"),  # malformed value
        ("design.cc=3", "design.cc: unknown key"),  # unknown key
        ("nosuch=3", "nosuch: unknown key"),  # unknown top-level key
        ("design.c=true", "design.c: must be"),  # wrong type
        ("t1=-1", "t1: must be > 0"),  # out of range, checked like the file
        ("design.c.x=3", "design.c is not a table, so it has no key 'x'"),  # through a non-table
        ("t1.x=3", "t1 is not a table"),  # through a non-table at the top level
    ],
)
def test_set_errors_name_the_option(assignment, needle, tmp_path, capsys):
    out = tmp_path / "out"
    path = write(tmp_path, QUICK)
    code, stdout, err = run_cli(["run", path, "--out", out, "--quiet", "--set", assignment], capsys)
    assert code == 2, err
    assert err.startswith(f"mascot: error: --set {assignment}: ") and err.count("\n") == 1, err
    assert needle in err, err
    assert "Traceback" not in err and stdout == ""
    assert not out.exists()


def test_set_blames_the_assignment_that_breaks_the_file(tmp_path, capsys):
    # the second assignment makes the document invalid; the first alone is fine
    path = write(tmp_path, QUICK)
    argv = ["run", path, "--out", tmp_path / "out", "--set", "design.c=4"]
    code, _, err = run_cli(argv + ["--set", "design.mu=[0.5, 0.5, 0.5]"], capsys)
    assert code == 2 and err.count("\n") == 1
    assert err.startswith("mascot: error: --set design.mu=[0.5, 0.5, 0.5]: design.mu"), err


@pytest.mark.parametrize(
    "argv, option",
    [
        (["--settling-band", "abc"], "--settling-band"),
        (["--settling-band", "0"], "--settling-band"),
        (["--settling-band", "-0.1"], "--settling-band"),
        (["--settling-band", "inf"], "--settling-band"),
        (["--settling-band", "0%"], "--settling-band"),
        (["--settling-band", "150%"], "--settling-band"),
        (["--settling-band", "x%"], "--settling-band"),
        (["--format", "jpg"], "--format"),
        (["--format", "png,,svg"], "--format"),
        (["--dpi", "0"], "--dpi"),
        (["--dpi", "many"], "--dpi"),
    ],
)
def test_output_options_are_checked_before_anything_runs(argv, option, tmp_path, capsys):
    out = tmp_path / "out"
    code, stdout, err = run_cli(["run", write(tmp_path, QUICK), "--out", out] + argv, capsys)
    assert code == 2, err
    assert err.startswith(f"mascot: error: {option}: ") and err.count("\n") == 1, err
    assert not out.exists() and stdout == ""


def _png_size(path):
    head = path.read_bytes()[:24]
    assert head[:8] == b"\x89PNG\r\n\x1a\n"
    return int.from_bytes(head[16:20], "big"), int.from_bytes(head[20:24], "big")


def test_run_overrides_band_formats_and_the_warning(tmp_path, capsys):
    """`--t1`, `--seed` and `--set` reach the run and the written scenario; a run too short
    to settle warns and says so in the table; `--settling-band` both ways; `--format`."""
    path = write(tmp_path, QUICK)
    out = tmp_path / "short"
    argv = ["run", path, "--out", out, "--quiet", "--t1", "0.5", "--seed", "7"]
    argv += ["--set", "design.c=4", "--set", "initial.x0.uniform=[[-2.0, 2.0], [-0.5, 0.5]]"]
    argv += ["--settling-band", "5%", "--format", "png,svg,pdf", "--dpi", "50"]
    code, stdout, err = run_cli(argv, capsys)
    assert code == 0, err
    ds, metrics = mascot.read_results(out)
    assert metrics["t1"] == 0.5 and metrics["t_final"] == pytest.approx(0.5)
    assert metrics["seed"] == 7
    assert ds["time"].values[-1] == pytest.approx(0.5)
    doc = tomllib.loads((out / "scenario.toml").read_text(encoding="utf-8"))
    assert doc["t1"] == 0.5 and doc["seed"] == 7 and doc["design"]["c"] in (4, [4, 4])
    x0 = np.asarray(doc["initial"]["x0"])
    assert np.all(np.abs(x0[:, 0]) <= 2.0) and np.any(np.abs(x0[:, 0]) > 1.0)
    # the band: 5 % of the initial spread; never entered in 0.5 s
    assert metrics["settling_band"] == pytest.approx(0.05 * metrics["initial_spread"])
    assert metrics["settling_band_rule"] == "5% of the initial spread"
    assert metrics["settling_time"] is None
    warnings = [line for line in err.splitlines() if line.startswith("mascot: warning: ")]
    assert len(warnings) == 1, err
    assert "never stays within the settling band" in warnings[0] and "--t1" in warnings[0]
    assert "ok (not" in stdout and "settled)" in stdout
    lines = err.strip().splitlines()
    assert lines[-1] == f"results written to {out}/"
    assert lines[-2].startswith("my_network: ok (not settled); final spread ")
    # every figure in every format, the PNGs at 50 dpi
    stems = {p.stem for p in out.glob("*.png")}
    assert {"x1", "spread", "controls", "topology"} <= stems
    for stem in stems:
        for ext in ("svg", "pdf"):
            assert (out / f"{stem}.{ext}").stat().st_size > 0, (stem, ext)
    assert (out / "x1.svg").read_text(encoding="utf-8").lstrip().startswith("<?xml")
    assert (out / "x1.pdf").read_bytes()[:5] == b"%PDF-"
    # an absolute band that the spread is inside from the start: settled at t0, no warning
    out2 = tmp_path / "wide"
    argv = ["run", path, "--out", out2, "--quiet", "--t1", "0.5", "--settling-band", "1e3"]
    code, stdout, err = run_cli(argv, capsys)
    assert code == 0, err
    _, m2 = mascot.read_results(out2)
    assert m2["settling_band"] == 1e3 and m2["settling_band_rule"] == "absolute: 1000"
    assert m2["settling_time"] == 0.0
    assert "warning" not in err and "not settled" not in stdout
    files = [p for p in out2.iterdir() if p.is_file() and not p.name.startswith(".")]
    assert {p.suffix for p in files} == {".png", ".nc", ".json", ".toml"}
    w, h = _png_size(out2 / "x1.png")
    w50, h50 = _png_size(out / "x1.png")
    assert w == pytest.approx(w50 * 120 / 50, abs=2) and h == pytest.approx(h50 * 120 / 50, abs=2)


# -- check: keys without effect, the gains ----------------------------------------------------


def test_check_warns_about_root_gamma_without_a_root(tmp_path, capsys):
    text = QUICK.replace("[design]\n", "[design]\nroot_gamma = 0.5\n")
    assert text != QUICK
    code, out, err = run_cli(["check", write(tmp_path, text)], capsys)
    assert code == 0, out + err
    line = next(li for li in out.splitlines() if "[warn]" in li)
    assert line.startswith("  [warn] no effect: design.root_gamma: root_gamma = 0.5 has no")
    assert "case C1" in line
    assert out.strip().splitlines()[-1] == "result: all assumptions hold (1 warning)"


def test_check_prints_the_gains_and_their_signs(tmp_path, capsys):
    code, out, _ = run_cli(["check", write(tmp_path, QUICK)], capsys)
    assert code == 0
    lines = out.splitlines()
    k = lines.index("gains g_{i,l} (sign) per agent and step")
    assert lines[k + 1].split() == ["agent", "g_1", "g_2"]
    # a = 1 + 0.1 i (agent 3: 2), b = k0 (-1)^i
    rows = [li.split() for li in lines[k + 2 : k + 6]]
    assert [r[0] for r in rows] == ["1", "2", "3", "4"]
    assert rows[0][1:3] == ["1.1", "(+)"] and rows[2][1:3] == ["2", "(+)"]
    signs = [r[4] for r in rows]
    assert signs[0] != signs[1] and signs[0] == signs[2] and signs[1] == signs[3]
    assert lines[k + 6].split()[0] == "signs"


def test_check_shows_the_first_50_agents_gains(tmp_path, capsys):
    text = QUICK.replace(
        "n = 4\nedges = [[1, 2], [2, 3], [3, 4], [4, 1]]", 'n = 60\ngenerator = "ring"'
    )
    text = text.replace("[[agents.override]]\nindex = 3", "[[agents.override]]\nindex = 3\n")
    assert text != QUICK
    code, out, err = run_cli(["check", write(tmp_path, text)], capsys)
    assert code == 0, out + err
    lines = out.splitlines()
    k = lines.index("gains g_{i,l} (sign) per agent and step")
    assert lines[k + 51].split()[0] == "50"
    assert lines[k + 52].strip() == "... 10 more agents (60 in all)"
    assert lines[k + 53].split()[:3] == ["signs", "g_1:", "60"]
