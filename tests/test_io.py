"""Tests of mascot._io: netCDF and JSON round trips, and the atomic output folder."""

from __future__ import annotations

import dataclasses
import json
import math
import os
from pathlib import Path

import numpy as np
import pytest
import xarray as xr
from matplotlib.figure import Figure

from mascot._errors import MascotError
from mascot._io import MARKER, OutputDirError, check_output_dir, read_results, write_results
from mascot._metrics import Metrics

SCENARIO = '[case]\nname = "tiny"\n# a comment kept verbatim\n'


def make_dataset(n: int = 3, m: int = 2, q: int = 3, samples: int = 11) -> xr.Dataset:
    """A small dataset with the schema of a simulation result."""
    rng = np.random.default_rng(0)
    time = np.linspace(0.0, 1.0, samples)
    shape = (samples, n, m)
    data = {
        name: (("time", "agent", "step"), rng.normal(size=shape))
        for name in ("x", "xi", "z", "alpha", "k", "nussbaum", "zeta")
    }
    data["k"][1][:, :, 0] = np.nan  # a known-gain step has no k
    theta = rng.normal(size=(samples, n, m, q))
    theta[:, :, 0, 1:] = np.nan  # padding
    data["theta_hat"] = (("time", "agent", "step", "theta"), theta)
    data["u"] = (("time", "agent"), rng.normal(size=(samples, n)))
    x1 = data["x"][1][:, :, 0]
    data["spread"] = (("time",), x1.max(axis=1) - x1.min(axis=1))
    coords = {
        "time": time,
        "agent": np.arange(1, n + 1),
        "step": np.arange(1, m + 1),
        "theta": np.arange(1, q + 1),
    }
    attrs = {
        "scenario": SCENARIO,
        "mascot_version": "0.1.0",
        "name": "tiny",
        "steps": 120,
        "rejected_steps": 3,
        "rhs_evaluations": 800,
        "jacobian_evaluations": 12,
        "wall_time_s": 0.25,
        "message": None,
        "adaptive": True,
    }
    return xr.Dataset(data, coords=coords, attrs=attrs)


def figure() -> Figure:
    fig = Figure()
    fig.subplots().plot([0, 1], [1, 0])
    return fig


def listing(path):
    return sorted(p.relative_to(path).as_posix() for p in path.rglob("*"))


def strict_json(text: str):
    def refuse(constant):
        raise AssertionError(f"non-strict JSON constant {constant}")

    return json.loads(text, parse_constant=refuse)


def test_round_trip(tmp_path):
    ds = make_dataset()
    out = write_results(
        tmp_path / "run",
        dataset=ds,
        metrics={"final_spread": 0.01},
        scenario_text=SCENARIO,
        figures={"states": figure()},
    )
    assert out == tmp_path / "run"
    assert listing(out) == [
        ".mascot-output",
        "metrics.json",
        "scenario.toml",
        "states.png",
        "trajectory.nc",
    ]
    assert (out / "scenario.toml").read_text() == SCENARIO
    back, metrics = read_results(out)
    assert dict(back.sizes) == dict(ds.sizes)
    for name, var in ds.variables.items():
        assert back[name].dims == var.dims
        np.testing.assert_array_equal(back[name].values, var.values)
        assert back[name].dtype == var.dtype
    assert back["time"].dtype == np.float64
    expected = {k: v for k, v in ds.attrs.items() if v is not None}
    expected.update(adaptive=1, complete=1)
    assert {
        k: (v.item() if isinstance(v, np.generic) else v) for k, v in back.attrs.items()
    } == expected
    assert back["x"].encoding["zlib"] and back["x"].encoding["complevel"] == 4
    assert metrics == {"final_spread": 0.01, "complete": True, "non_finite_replaced": []}
    assert "complete" not in ds.attrs  # the caller's dataset is not modified


def test_a_metrics_object_is_written_as_its_dict(tmp_path):
    fields = {f.name: None for f in dataclasses.fields(Metrics)}
    metrics = Metrics(**{**fields, "final_spread": 0.5, "peak_abs_u": [1.0, math.inf]})
    out = write_results(
        tmp_path / "run", dataset=make_dataset(), metrics=metrics, scenario_text=SCENARIO
    )
    content = strict_json((out / "metrics.json").read_text())
    expected = {**metrics.to_dict(), "peak_abs_u": [1.0, None], "complete": True}
    assert content == {**expected, "non_finite_replaced": ["peak_abs_u[1]"]}


def test_metrics_strict_json(tmp_path):
    metrics = {
        "a": float("nan"),
        "b": np.float32(np.inf),
        "c": np.arange(3),
        "d": {"e": [1.0, -math.inf], "f": np.bool_(True)},
        "g": np.int64(7),
    }
    out = write_results(
        tmp_path / "run",
        dataset=make_dataset(),
        metrics=metrics,
        scenario_text=SCENARIO,
        complete=False,
    )
    content = strict_json((out / "metrics.json").read_text())
    assert content["a"] is None and content["b"] is None
    assert content["c"] == [0, 1, 2] and content["g"] == 7
    assert content["d"] == {"e": [1.0, None], "f": True}
    assert content["non_finite_replaced"] == ["a", "b", "d.e[1]"]
    assert content["complete"] is False
    assert read_results(out)[0].attrs["complete"] == 0


def test_unsupported_metric_is_refused_before_writing(tmp_path):
    with pytest.raises(MascotError, match="metrics"):
        write_results(
            tmp_path / "run",
            dataset=make_dataset(),
            metrics={"bad": object()},
            scenario_text=SCENARIO,
        )
    assert listing(tmp_path) == []


def test_refuses_non_empty_without_force(tmp_path):
    out = tmp_path / "run"
    out.mkdir()
    (out / "old.txt").write_text("keep me")
    with pytest.raises(OutputDirError, match="not empty") as info:
        check_output_dir(out, force=False)
    assert str(out) in str(info.value)
    with pytest.raises(OutputDirError, match="force") as info:
        write_results(out, dataset=make_dataset(), metrics={}, scenario_text=SCENARIO)
    assert "pass force=True" in str(info.value) and "--force" not in str(info.value)
    with pytest.raises(OutputDirError, match="pass --force") as info:
        check_output_dir(out, force=False, option="--force")
    assert "force=True" not in str(info.value)
    assert listing(out) == ["old.txt"] and (out / "old.txt").read_text() == "keep me"
    assert listing(tmp_path) == ["run", "run/old.txt"]
    with pytest.raises(OutputDirError, match="not written by mascot"):
        check_output_dir(out, force=True)  # --force replaces only what mascot wrote
    (out / MARKER).write_text("")
    assert check_output_dir(out, force=True) == out


def test_force_refuses_a_folder_mascot_did_not_write(tmp_path):
    out = tmp_path / "run"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    with pytest.raises(OutputDirError, match=r"no \.mascot-output file"):
        write_results(out, dataset=make_dataset(), metrics={}, scenario_text=SCENARIO, force=True)
    assert listing(tmp_path) == ["run", "run/notes.txt"]


def test_force_replaces(tmp_path):
    out = tmp_path / "run"
    out.mkdir()
    (out / "old.txt").write_text("old")
    (out / MARKER).write_text("")
    write_results(out, dataset=make_dataset(), metrics={}, scenario_text=SCENARIO, force=True)
    assert "old.txt" not in listing(out) and "trajectory.nc" in listing(out)
    assert [p.name for p in tmp_path.iterdir()] == ["run"]


def test_empty_existing_dir_is_accepted(tmp_path):
    out = tmp_path / "run"
    out.mkdir()
    check_output_dir(out, force=False)
    write_results(out, dataset=make_dataset(), metrics={}, scenario_text=SCENARIO)
    assert "metrics.json" in listing(out)
    assert [p.name for p in tmp_path.iterdir()] == ["run"]


def test_missing_parents_are_created(tmp_path):
    out = write_results(
        tmp_path / "a" / "b", dataset=make_dataset(), metrics={}, scenario_text=SCENARIO
    )
    assert (out / "trajectory.nc").is_file()


def test_out_is_a_file(tmp_path):
    out = tmp_path / "run"
    out.write_text("a file")
    for force in (False, True):
        with pytest.raises(OutputDirError, match="not a folder"):
            write_results(
                out, dataset=make_dataset(), metrics={}, scenario_text=SCENARIO, force=force
            )
    assert out.read_text() == "a file"


class Boom(Exception):
    pass


class FailingFigure(Figure):
    def savefig(self, *args, **kwargs):
        raise Boom("disk full")


@pytest.mark.parametrize("force", [False, True])
def test_failure_mid_write_leaves_previous_content(tmp_path, force):
    out = tmp_path / "run"
    out.mkdir()
    if force:
        (out / "old.txt").write_text("old")
        (out / MARKER).write_text("")
    before = listing(out)
    with pytest.raises(Boom):
        write_results(
            out,
            dataset=make_dataset(),
            metrics={},
            scenario_text=SCENARIO,
            figures={"a": figure(), "b": FailingFigure()},
            force=force,
        )
    assert listing(out) == before
    assert [p.name for p in tmp_path.iterdir()] == ["run"]


def test_keyboard_interrupt_mid_write(tmp_path, monkeypatch):
    import mascot._io as io

    out = tmp_path / "run"
    write_results(out, dataset=make_dataset(), metrics={"v": 1}, scenario_text=SCENARIO)
    before = (out / "metrics.json").read_text()

    def interrupt(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(io, "_fsync", interrupt)
    with pytest.raises(KeyboardInterrupt):
        write_results(
            out, dataset=make_dataset(), metrics={"v": 2}, scenario_text=SCENARIO, force=True
        )
    assert (out / "metrics.json").read_text() == before
    assert [p.name for p in tmp_path.iterdir()] == ["run"]


def test_bad_arguments(tmp_path):
    ds = make_dataset()
    with pytest.raises(MascotError, match="dataset"):
        write_results(tmp_path / "r", dataset={"x": 1}, metrics={}, scenario_text="")
    with pytest.raises(MascotError, match="scenario_text"):
        write_results(tmp_path / "r", dataset=ds, metrics={}, scenario_text=b"x")
    with pytest.raises(MascotError, match="file stem"):
        write_results(
            tmp_path / "r", dataset=ds, metrics={}, scenario_text="", figures={"../x": figure()}
        )
    with pytest.raises(OutputDirError, match="missing"):
        read_results(tmp_path)
    assert listing(tmp_path) == []


def test_failed_final_move_restores_previous_folder(tmp_path, monkeypatch):
    import mascot._io as io

    out = tmp_path / "run"
    out.mkdir()
    (out / "old.txt").write_text("old")
    (out / MARKER).write_text("")
    rename = io.os.rename
    aside = []

    def rename_then_fail(src, dst):
        if Path(src) == out:
            aside.append(dst)
        elif aside and Path(src) != Path(aside[0]):  # the new folder, the old one aside
            raise OSError("simulated failure")
        rename(src, dst)

    monkeypatch.setattr(io.os, "rename", rename_then_fail)
    with pytest.raises(OutputDirError, match="could not move"):
        write_results(out, dataset=make_dataset(), metrics={}, scenario_text=SCENARIO, force=True)
    assert aside and listing(out) == [".mascot-output", "old.txt"]
    assert [p.name for p in tmp_path.iterdir()] == ["run"]


def test_a_folder_filled_meanwhile_is_not_replaced(tmp_path, monkeypatch):
    """The emptiness of `out` is checked again by the final move itself (one rename): results
    another run wrote while this one went on stay, with or without `force`."""
    import mascot._io as io

    out = tmp_path / "run"
    umask = io._apply_umask

    def another_run_writes_first(tmp):
        umask(tmp)
        out.mkdir(exist_ok=True)
        (out / "theirs.txt").write_text("theirs")

    monkeypatch.setattr(io, "_apply_umask", another_run_writes_first)
    with pytest.raises(OutputDirError, match="another process"):
        write_results(out, dataset=make_dataset(), metrics={}, scenario_text=SCENARIO)
    assert listing(out) == ["theirs.txt"]
    (out / "theirs.txt").unlink()  # empty when checked, filled before the move
    with pytest.raises(OutputDirError, match="did not write"):
        write_results(out, dataset=make_dataset(), metrics={}, scenario_text=SCENARIO, force=True)
    assert listing(out) == ["theirs.txt"]
    assert [p.name for p in tmp_path.iterdir()] == ["run"]


def test_only_dead_processes_leftovers_are_removed(tmp_path):
    import subprocess
    import sys

    dead = subprocess.Popen([sys.executable, "-c", ""])
    dead.wait()
    stale = [f".run.tmp-{dead.pid}-a1b2c3d4", f".run.old-{dead.pid}-0f0f0f0f"]
    kept = [
        f".run.tmp-{os.getpid()}-inuse000",  # this process: in use
        ".run.tmp-1-inuse111",  # a process that is alive
        ".run.tmp-oldstyle",  # no process named: not known to be a leftover
        f".other.tmp-{dead.pid}-a1b2c3d4",  # beside another folder
    ]
    for name in stale + kept:
        (tmp_path / name).mkdir()
        (tmp_path / name / "trajectory.nc").write_text("half")
    write_results(tmp_path / "run", dataset=make_dataset(), metrics={}, scenario_text=SCENARIO)
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(["run", *kept])


def test_the_folder_and_files_follow_the_umask(tmp_path):
    previous = os.umask(0o027)
    try:
        out = write_results(
            tmp_path / "run", dataset=make_dataset(), metrics={}, scenario_text=SCENARIO
        )
    finally:
        os.umask(previous)
    assert out.stat().st_mode & 0o777 == 0o750
    assert {p.stat().st_mode & 0o777 for p in out.iterdir()} == {0o640}
    assert (out / MARKER).read_text().startswith("written by mascot ")


def test_the_input_may_not_be_inside_out(tmp_path):
    source = tmp_path / "s.toml"
    source.write_text(SCENARIO)
    for out in (tmp_path, tmp_path / "."):
        with pytest.raises(OutputDirError, match="contains the input"):
            check_output_dir(out, force=True, inputs=[source])
    assert check_output_dir(tmp_path / "run", force=True, inputs=[source]) == tmp_path / "run"
    assert listing(tmp_path) == ["s.toml"]  # the writability probe leaves nothing
