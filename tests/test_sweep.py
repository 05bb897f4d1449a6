"""Sweep files without a cluster: their reading and validation, the catalogue of bad sweep
files (tests/bad_sweeps/: one line, exit 2, nothing written), the task planning and a task
run in this process."""

import math
import sys

import numpy as np
import pytest
from helpers import ROOT, run_cli

from mascot import ScenarioError
from mascot._sweep._run import plan_tasks
from mascot._sweep._spec import load_sweep
from mascot._sweep._task import run_task

BAD = ROOT / "tests" / "bad_sweeps"
BASE = BAD / "base.toml"

# file stem -> a fragment of the one-line message (after "FILE: ")
CASES = {
    "unknown_key_path": 'axes."design.cc"[0] = 1.0: design.cc: unknown key',
    "empty_axis": 'axes."design.c": is empty; give at least one value',
    "linspace_zero": 'axes."design.c".linspace[2]: must be an integer >= 1, got 0',
    "lhs_non_numeric": 'axes."design.nussbaum": a Latin hypercube needs a numeric key',
    "members_zero": "members: must be an integer >= 1, got 0",
    "missing_base": "scenario: cannot read 'no_such_scenario.toml' (relative to the sweep file)",
    "no_scenario": "scenario: missing",
    "no_axes": "axes: missing",
    "invalid_value": 'axes."design.c"[1] = -2.0: design.c[0]: must be > 0, got -2.0',
    "unknown_metric": "metrics[1]: unknown metric 'speed'",
    "logspace_negative": 'axes."design.c".logspace: logspace needs first and last > 0',
    "range_without_design": 'axes."design.c": a range axis needs [design] latin_hypercube',
    "unknown_top_key": "member: unknown key; a sweep file has",
    "broken_toml": "invalid TOML",
    "bad_key_path": "axes: 'design..c': is not a key path",
    "members_fixed_x0": "members: the scenario's initial.x0 is fixed",
    "axis_kind": "axes.\"design.c\": unknown axis kind 'arange'",
    "range_reversed": 'axes."design.c".range: needs low < high, got [2, 1]',
}


def test_catalogue_is_complete():
    files = {p.stem for p in BAD.glob("*.toml")} - {"base"}
    assert files == set(CASES)
    assert len(CASES) >= 10


@pytest.mark.parametrize("stem", sorted(CASES))
def test_bad_sweep_is_refused(stem):
    path = BAD / f"{stem}.toml"
    with pytest.raises(ScenarioError) as info:
        load_sweep(path)
    message = str(info.value)
    assert "\n" not in message
    assert message.startswith(f"{path}: ")
    assert CASES[stem] in message


@pytest.mark.parametrize("stem", sorted(CASES))
def test_bad_sweep_cli(stem, tmp_path, capsys):
    pytest.importorskip("distributed")
    out = tmp_path / "out"
    code, stdout, err = run_cli(["sweep", BAD / f"{stem}.toml", "--out", out], capsys)
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("mascot: error: ")
    assert CASES[stem] in lines[0]
    assert not out.exists()


def test_without_dask_one_line(tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "distributed", None)  # import distributed fails
    out = tmp_path / "out"
    sweep = tmp_path / "s.toml"
    sweep.write_text(f'scenario = "{BASE}"\n[axes]\n"design.c" = [1.0]\n')
    code, _, err = run_cli(["sweep", sweep, "--out", out], capsys)
    assert code == 2
    assert (
        err.strip()
        == 'mascot: error: mascot sweep needs Dask distributed: pip install "mascot[sweep]"'
    )
    assert not out.exists()


X0_AXIS = (
    '"initial.x0" = [{uniform = [-1.0, 1.0]}, {uniform = [-2.0, 2.0]}, {uniform = [0.0, 3.0]}]\n'
)


def _spec(tmp_path, body: str):
    path = tmp_path / "s.toml"
    path.write_text(f'scenario = "{BASE}"\n' + body)
    return load_sweep(path)


def test_grid_points_and_structures(tmp_path):
    spec = _spec(
        tmp_path,
        'members = 2\n[axes]\n"design.c" = [1.0, 2.0]\n"design.mu" = {linspace = [0.1, 1.0, 4]}\n'
        '"design.rho" = {logspace = [0.1, 10.0, 3]}\n',
    )
    assert spec.grid and spec.shape == (2, 4, 3)
    assert np.allclose(spec.axes["design.mu"], [0.1, 0.4, 0.7, 1.0])
    assert np.allclose(spec.axes["design.rho"], [0.1, 1.0, 10.0])
    assert len(spec.points) == 24
    # points in C order of the axes, each document carries its values
    assert spec.points[5] == {
        "design.c": 1.0,
        "design.mu": spec.axes["design.mu"][1],
        "design.rho": spec.axes["design.rho"][2],
    }
    assert spec.documents[5]["design"]["mu"] == pytest.approx(0.4)
    assert len(spec.groups) == 24


def test_initial_values_share_a_structure(tmp_path):
    spec = _spec(tmp_path, '[axes]\n"design.c" = [1.0, 2.0]\n' + X0_AXIS)
    # initial values do not change the compiled model: 2 structures of 3 points each
    assert [len(g) for g in spec.groups] == [3, 3]
    assert sorted(p for g in spec.groups for p in g) == list(range(6))


def test_latin_hypercube_strata(tmp_path):
    spec = _spec(
        tmp_path,
        "[design]\nlatin_hypercube = {samples = 10, seed = 3}\n"
        '[axes]\n"design.c" = {range = [1.0, 2.0]}\n"design.mu" = {range = [0.1, 1.1]}\n',
    )
    assert not spec.grid and spec.shape == (10,)
    for key, (lo, hi) in (("design.c", (1.0, 2.0)), ("design.mu", (0.1, 1.1))):
        strata = sorted(math.floor((v - lo) / (hi - lo) * 10) for v in spec.axes[key])
        assert strata == list(range(10))  # one sample in each of the 10 strata
    again = _spec(
        tmp_path,
        "[design]\nlatin_hypercube = {samples = 10, seed = 3}\n"
        '[axes]\n"design.c" = {range = [1.0, 2.0]}\n"design.mu" = {range = [0.1, 1.1]}\n',
    )
    assert again.points == spec.points


def test_inline_scenario_and_digest(tmp_path):
    base = BASE.read_text()
    inline = "\n".join(line for line in base.splitlines() if not line.startswith("#"))
    path = tmp_path / "inline.toml"
    import tomllib

    data = tomllib.loads(inline)
    spec = load_sweep({"scenario": data, "axes": {"design.c": [1.0, 3.0]}})
    assert spec.documents[1]["design"]["c"] == 3.0
    path.write_text(f'scenario = "{BASE}"\n[axes]\n"design.c" = [1.0, 3.0]\n')
    a = load_sweep(path).digest
    path.write_text(f'scenario = "{BASE}"\n[axes]\n"design.c" = [1.0, 4.0]\n')
    assert load_sweep(path).digest != a


def test_plan_tasks(tmp_path):
    spec = _spec(tmp_path, '[axes]\n"design.c" = [1.0, 2.0]\n' + X0_AXIS)
    tasks = plan_tasks(spec, set(range(6)), workers=2)
    # 6 points, 4 tasks per worker -> 1 point a task; tasks never mix structures
    assert sorted(p for t in tasks for p in t) == list(range(6))
    for t in tasks:
        assert len({spec.points[p]["design.c"] for p in t}) == 1
    assert [len(t) for t in plan_tasks(spec, set(range(6)), workers=1)] == [2, 1, 2, 1]
    assert plan_tasks(spec, {1, 4}, workers=2) == [[1], [4]]


def test_task_runs_members_in_process(tmp_path):
    spec = _spec(tmp_path, 'members = 3\nseed = 4\n[axes]\n"design.c" = [2.0]\n' + X0_AXIS)
    kw = dict(members=3, seed=4, metrics=spec.metrics, source=spec.source)
    res = run_task([0, 1], spec.documents[:2], **kw)
    again = run_task([1], [spec.documents[1]], **kw)
    p0, p1 = res["points"]
    assert p0["failed"] is None and len(p0["complete"]) == 3 and all(p0["complete"])
    assert all(len(p0[m]) == 3 for m in spec.metrics)
    # member b of point p draws from (seed, p, b): the same alone or batched with others
    assert np.allclose(again["points"][0]["final_spread"], p1["final_spread"], rtol=1e-9)
    assert not np.allclose(p0["final_spread"], p1["final_spread"])


def _results(spec, final_spread):
    """Task entries for every point of `spec`: run `b` of point `p` completes unless its
    final spread is NaN."""
    out = {}
    for p in range(len(spec.points)):
        values = [final_spread(p, b) for b in range(spec.members or 1)]
        out[p] = {
            "point": p,
            "failed": None,
            "complete": [bool(np.isfinite(v)) for v in values],
            "final_spread": [None if not np.isfinite(v) else v for v in values],
            "peak_abs_u_max": [1.0 + p] * len(values),
            "settling_time": [None] * len(values),
        }
    return out


def test_dataset_figures_and_best(tmp_path):
    from mascot._sweep._plot import best_points, sweep_figures
    from mascot._sweep._result import assemble, summary

    spec = _spec(
        tmp_path, 'members = 3\n[axes]\n"design.c" = [1.0, 2.0, 4.0]\n"design.mu" = [0.5, 1.0]\n'
    )
    res = _results(spec, lambda p, b: np.nan if (p, b) == (0, 0) else 0.1 * (p + 1) + 0.01 * b)
    del res[5]["complete"], res[5]["final_spread"]
    res[5]["failed"] = "KilledWorker: too many deaths"
    ds = assemble(spec, res)
    assert ds["complete"].dims == ("design.c", "design.mu", "member")
    assert ds["complete"].values[0, 0].tolist() == [0, 1, 1]
    assert ds["complete"].values[2, 1].tolist() == [0, 0, 0]  # point 5 failed
    assert np.isnan(ds["final_spread"].values[0, 0, 0])
    info = summary(spec, res, 1.0)
    assert info["points_failed"] == 1 and info["failed"][0]["point"] == 5
    assert info["failed"][0]["values"] == {"design.c": 4.0, "design.mu": 1.0}
    assert info["points_with_incomplete_runs"] == 1 and info["runs_complete"] == 14
    paths = sweep_figures(ds, tmp_path)
    assert [p.name for p in paths] == ["map_design_c__design_mu.png"]
    best = best_points(ds, "final_spread", 2)
    assert best[0]["values"] == {"design.c": 1.0, "design.mu": 0.5}
    assert best[0]["final_spread"] == pytest.approx(0.115)  # median of the 2 completed runs
    assert best[0]["success_rate"] == pytest.approx(2 / 3)
    assert best[1]["values"] == {"design.c": 1.0, "design.mu": 1.0}

    one = _spec(tmp_path, 'members = 4\n[axes]\n"design.c" = [1.0, 2.0, 4.0]\n')
    ds1 = assemble(one, _results(one, lambda p, b: 1.0 / (p + 1) + 0.1 * b))
    assert [p.name for p in sweep_figures(ds1, tmp_path)] == ["metrics_design_c.png"]
    assert best_points(ds1, "final_spread", 1)[0]["values"] == {"design.c": 4.0}
