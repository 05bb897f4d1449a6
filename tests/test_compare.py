"""`mascot compare` and `mascot.compare` (mascot._compare, mascot._plot_compare): runs side by
side, checked against each run's own metrics.json."""

from __future__ import annotations

import contextlib
import io
import json
import shutil
import struct
from pathlib import Path

import numpy as np
import pytest
import xarray as xr
from helpers import SCENARIOS

from mascot._cli import main
from mascot._compare import COMPARED, Comparison, compare, format_value, lookup
from mascot._errors import MascotError
from mascot._plot_compare import comparison_figures, plot_compare_inputs

KEYS = [key for key, _ in COMPARED]
FIGURES = ("outputs", "spread", "inputs")
PNG = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def runs(tmp_path_factory) -> list[Path]:
    """Three short real runs: Example 2 and Example 1 S2 of the paper, and Example 2 again with
    another design constant (the same scenario name)."""
    base = tmp_path_factory.mktemp("runs")
    common = ["--t1", "1", "--quiet", "--rtol", "1e-6", "--atol", "1e-9"]
    cases = ["--cases", "example2", "example1_s2"]
    assert main(["reproduce", "--out", str(base / "paper"), *common, *cases]) == 0
    c2 = ["--t1", "1", "--quiet", "--set", "design.c=2"]
    assert main(["run", str(SCENARIOS / "example2.toml"), "--out", str(base / "c2"), *c2]) == 0
    return [base / "paper" / "example2", base / "paper" / "example1_s2", base / "c2"]


@pytest.fixture(scope="module")
def written(runs, tmp_path_factory) -> tuple[Path, str, str]:
    """`mascot compare` on the three runs: `(out, stdout, stderr)`."""
    out = tmp_path_factory.mktemp("compare") / "cmp"
    stdout, stderr = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(stdout), contextlib.redirect_stderr(stderr):
        code = main(["compare", *map(str, runs), "--out", str(out)])
    assert code == 0, stderr.getvalue()
    return out, stdout.getvalue(), stderr.getvalue()


def _png_size(path: Path) -> tuple[int, int]:
    head = path.read_bytes()[:24]
    assert head[:8] == PNG, f"{path.name} is not a PNG"
    return struct.unpack(">II", head[16:24])


def _tree(root: Path) -> list[tuple[str, int]]:
    """Every path below `root` with its modification time: what a refused command must leave
    as it was."""
    return sorted((str(p.relative_to(root)), p.stat().st_mtime_ns) for p in root.rglob("*"))


# -- the table ----------------------------------------------------------------------------


def test_the_table_holds_each_runs_metrics_json(runs, written):
    out, _, _ = written
    table = json.loads((out / "comparison.json").read_text(encoding="utf-8"))
    assert table["metrics"] == KEYS
    assert len(table["runs"]) == len(runs)
    for entry, folder in zip(table["runs"], runs, strict=True):
        own = json.loads((folder / "metrics.json").read_text(encoding="utf-8"))
        assert entry["folder"] == str(folder.resolve())
        assert list(entry["metrics"]) == KEYS
        for key in KEYS:
            expected = own
            for part in key.split("."):  # the key path, read by hand
                expected = expected.get(part) if isinstance(expected, dict) else None
            assert entry["metrics"][key] == expected, key
        # the values every run has, and that this version writes
        assert entry["metrics"]["complete"] is True
        assert entry["metrics"]["final_spread"] == own["final_spread"] > 0
        assert entry["metrics"]["peak_abs_u_max"] == own["peak_abs_u_max"]
        assert entry["metrics"]["solver.wall_time_s"] == own["solver"]["wall_time_s"]


def test_labels_are_the_scenario_names_made_unique(written):
    out, _, _ = written
    table = json.loads((out / "comparison.json").read_text(encoding="utf-8"))
    labels = [entry["label"] for entry in table["runs"]]
    assert labels == ["example2", "example1_s2", "example2 (2)"]
    assert [entry["name"] for entry in table["runs"]] == ["example2", "example1_s2", "example2"]


def test_the_json_parses_and_round_trips(runs, written):
    out, _, _ = written
    text = (out / "comparison.json").read_text(encoding="utf-8")
    table = json.loads(text)
    assert json.dumps(table, indent=2, allow_nan=False) + "\n" == text
    again = compare(runs)  # the same runs in Python: the same table
    assert isinstance(again, Comparison)
    assert again.to_dict() == table


def test_the_markdown_has_the_header_and_one_row_per_run(runs, written):
    out, _, _ = written
    lines = (out / "comparison.md").read_text(encoding="utf-8").splitlines()
    table = [line for line in lines if line.startswith("|")]
    header, rule, *rows = table
    cells = [c.strip() for c in header.strip("|").split(" | ")]
    assert cells == ["run", *(h.replace("|", "\\|") for _, h in COMPARED)]
    assert len(rule.strip("|").split("|")) == len(cells)
    assert len(rows) == len(runs)
    for row, folder, label in zip(
        rows, runs, ["example2", "example1_s2", "example2 (2)"], strict=True
    ):
        values = [c.strip() for c in row.strip().removeprefix("|").removesuffix("|").split(" | ")]
        assert values[0] == label
        own = json.loads((folder / "metrics.json").read_text(encoding="utf-8"))
        for key, cell in zip(KEYS, values[1:], strict=True):
            assert cell == format_value(key, lookup(own, key)), key
            if lookup(own, key) is None and key != "settling_time":
                assert cell == "–", key
    for name in FIGURES:
        assert f"({name}.png)" in "\n".join(lines)


def test_the_terminal_table_has_one_line_per_metric(written):
    _, stdout, stderr = written
    lines = stdout.splitlines()
    assert len(lines) == 1 + len(COMPARED)
    assert lines[0].split() == ["example2", "example1_s2", "example2", "(2)"]
    for line, (_, heading) in zip(lines[1:], COMPARED, strict=True):
        assert line.startswith(heading)
    # aligned: every value column ends where its label ends
    assert len({len(line) for line in lines}) == 1
    assert stderr.count("\n") == 1 and "comparison written to" in stderr


def test_numbers_read_with_three_significant_digits():
    assert format_value("final_spread", 1234.5678) == "1.23e+03"
    assert format_value("final_spread", 0.012345) == "0.0123"
    assert format_value("final_spread", 2.0) == "2"
    assert format_value("messages.lost", 12345) == "12345"  # counts in full
    assert format_value("complete", True) == "yes" and format_value("complete", False) == "no"
    assert format_value("practical_bound", None) == "–"
    assert format_value("settling_time", None) == "never"
    assert format_value("controller", "known_gains") == "known_gains"


def test_key_paths_are_read_with_get():
    m = {"messages": None, "solver": {"wall_time_s": 1.5}, "final_spread": 0.1}
    assert lookup(m, "messages.lost") is None  # null where it does not apply
    assert lookup(m, "control_energy_total") is None  # missing in an older folder
    assert lookup(m, "solver.wall_time_s") == 1.5
    assert lookup({"messages": {"lost": 3}}, "messages.lost") == 3


def test_an_older_folder_without_the_new_keys(runs, tmp_path):
    """A metrics.json without a compared key (an older version, or a key removed) gives null
    in the JSON and `–` in the Markdown."""
    old = tmp_path / "old"
    shutil.copytree(runs[0], old)
    own = json.loads((old / "metrics.json").read_text(encoding="utf-8"))
    for key in ("solver", "peak_abs_u_max", "controller", "messages", "practical_bound"):
        own.pop(key, None)
    (old / "metrics.json").write_text(json.dumps(own), encoding="utf-8")
    c = compare([runs[1], old], out=tmp_path / "cmp")
    assert c.rows[1]["solver.wall_time_s"] is None and c.rows[1]["peak_abs_u_max"] is None
    table = json.loads((tmp_path / "cmp" / "comparison.json").read_text(encoding="utf-8"))
    assert table["runs"][1]["metrics"]["peak_abs_u_max"] is None
    row = [line for line in c.markdown().splitlines() if line.startswith("| example2 |")][0]
    cells = [x.strip() for x in row.strip("|").split(" | ")]
    assert cells[1 + KEYS.index("peak_abs_u_max")] == "–"
    assert cells[1 + KEYS.index("solver.wall_time_s")] == "–"


# -- the figures --------------------------------------------------------------------------


def test_the_figures_are_png(written):
    out, _, _ = written
    for name in FIGURES:
        width, height = _png_size(out / f"{name}.png")
        assert width >= 600 and height >= 300, name
    assert (out / ".mascot-output").is_file()
    assert sorted(p.name for p in out.iterdir()) == sorted(
        [".mascot-output", "comparison.json", "comparison.md", *(f"{n}.png" for n in FIGURES)]
    )


def test_the_figures_show_every_run(runs):
    c = compare(runs)
    figs = comparison_figures(c)
    assert set(figs) == set(FIGURES)
    outputs = figs["outputs"].axes
    assert [ax.get_title(loc="left") for ax in outputs] == list(c.labels)
    for ax, ds in zip(outputs, c.datasets, strict=True):  # one line per agent: y itself
        lines = [ln for ln in ax.get_lines() if ln.get_label().startswith("agent ")]
        assert len(lines) == ds.sizes["agent"]
        np.testing.assert_array_equal(lines[0].get_ydata(), ds["y"].values[:, 0])
    spread = figs["spread"].axes[0]
    assert spread.get_yscale() == "log"
    labelled = [ln for ln in spread.get_lines() if ln.get_label() in c.labels]
    assert [ln.get_label() for ln in labelled] == list(c.labels)
    for ln, ds in zip(labelled, c.datasets, strict=True):
        np.testing.assert_array_equal(ln.get_ydata(), ds["spread"].values)


def test_a_commanded_input_is_drawn_dashed(runs):
    """A run whose dataset has `u_c` (an actuator limit): `u_c` dashed, `u` solid, in the
    agent's colour, and the limit dotted."""
    ds, metrics = (
        xr.load_dataset(runs[1] / "trajectory.nc"),
        json.loads((runs[1] / "metrics.json").read_text(encoding="utf-8")),
    )
    limit = 0.5
    limited = ds.copy()
    limited["u_c"] = ds["u"]
    limited["u"] = ds["u"].clip(-limit, limit)
    limited.attrs["actuator_limit"] = limit
    c = compare([(ds, metrics), (limited, metrics)], labels=["paper", "rudder limit"])
    assert c.folders == (None, None)
    fig = plot_compare_inputs(c)
    axes = np.array(fig.axes).reshape(2, 2)
    n = ds.sizes["agent"]
    for ax in axes[0]:  # no commanded input: no dashed line
        assert not [ln for ln in ax.get_lines() if ln.get_linestyle() == "--"]
    left = axes[1, 0]
    dashed = [ln for ln in left.get_lines() if ln.get_linestyle() == "--"]
    solid = [ln for ln in left.get_lines() if ln.get_label().startswith("agent ")]
    assert len(dashed) == len(solid) == n
    for d, s, k in zip(dashed, solid, range(n), strict=True):
        assert d.get_color() == s.get_color() == f"C{k}"
        np.testing.assert_array_equal(d.get_ydata(), limited["u_c"].values[:, k])
        assert np.max(np.abs(s.get_ydata())) <= limit
    dotted = sorted(ln.get_ydata()[0] for ln in left.get_lines() if ln.get_linestyle() == ":")
    assert dotted == [-limit, limit]
    low, high = left.get_ylim()  # scaled to the applied input, not to the larger command
    assert -2 * limit < low < -limit and limit < high < 2 * limit


# -- the Python API -----------------------------------------------------------------------


def test_labels_given_replace_the_names(runs):
    c = compare(runs[:2], labels=["paper", "other"])
    assert c.labels == ("paper", "other")
    assert "datasets" not in repr(c) and "paper" in repr(c)


def test_an_ensemble_or_a_single_run_is_refused(runs):
    ds = xr.load_dataset(runs[0] / "trajectory.nc")
    metrics = json.loads((runs[0] / "metrics.json").read_text(encoding="utf-8"))
    stacked = ds.expand_dims(member=2)
    with pytest.raises(MascotError, match="ensemble"):
        compare([(ds, metrics), (stacked, metrics)])
    with pytest.raises(MascotError, match="at least two runs"):
        compare([runs[0]])
    with pytest.raises(MascotError, match="list of two or more"):
        compare(str(runs[0]))
    with pytest.raises(MascotError, match=r"runs\[1\] must be"):
        compare([runs[0], 3])


# -- bad input: one line, exit 2, nothing written -------------------------------------------


def _bad_cases(runs: list[Path], tmp: Path) -> dict[str, tuple[list[str], str]]:
    a, b = map(str, runs[:2])
    empty = tmp / "empty"
    empty.mkdir()
    half = tmp / "half"
    half.mkdir()
    shutil.copy(runs[0] / "metrics.json", half / "metrics.json")
    foreign = tmp / "foreign"
    foreign.mkdir()
    (foreign / "notes.txt").write_text("mine\n", encoding="utf-8")
    previous = tmp / "previous"
    previous.mkdir()
    (previous / ".mascot-output").write_text("written by mascot\n", encoding="utf-8")
    out = str(tmp / "out")
    return {
        "one folder": ([a, "--out", out], "at least two runs"),
        "no folder": (["--out", out], "DIR"),
        "not a run folder": ([a, str(empty), "--out", out], "missing trajectory.nc and metrics"),
        "half a run folder": ([a, str(half), "--out", out], "missing trajectory.nc;"),
        "no such folder": ([a, str(tmp / "nowhere"), "--out", out], "no such folder"),
        "a folder twice": ([a, b, a, "--out", out], "given twice"),
        "a folder twice by another path": (
            [a, str(Path(a) / ".." / Path(a).name), "--out", out],
            "given twice",
        ),
        "out is an input": ([a, b, "--out", a], "is one of the runs"),
        "out holds an input": ([a, b, "--out", str(Path(a).parent)], "contains the input"),
        "out exists": ([a, b, "--out", str(previous)], "--force"),
        "out not mascot's": ([a, b, "--out", str(foreign), "--force"], ".mascot-output"),
        "too few labels": ([a, b, "--out", out, "--label", "x"], "1 label(s) given for 2"),
        "too many labels": (
            [a, b, "--out", out, "--label", "x", "--label", "y", "--label", "z"],
            "3 label(s)",
        ),
        "a label twice": ([a, b, "--out", out, "--label", "x", "--label", "x"], "twice"),
        "no --out": ([a, b], "--out"),
    }


CASES = [
    "one folder",
    "no folder",
    "not a run folder",
    "half a run folder",
    "no such folder",
    "a folder twice",
    "a folder twice by another path",
    "out is an input",
    "out holds an input",
    "out exists",
    "out not mascot's",
    "too few labels",
    "too many labels",
    "a label twice",
    "no --out",
]


@pytest.mark.parametrize("case", CASES)
def test_bad_input_is_one_line_exit_2_and_writes_nothing(case, runs, tmp_path, capsys):
    argv, expected = _bad_cases(runs, tmp_path)[case]
    watched = [tmp_path, runs[0].parent.parent]
    before = [_tree(root) for root in watched]
    assert main(["compare", *argv]) == 2
    out, err = capsys.readouterr()
    assert out == ""
    assert err.count("\n") == 1 and err.startswith("mascot: error: "), err
    assert "Traceback" not in err and expected in err, err
    assert [_tree(root) for root in watched] == before
    assert not (tmp_path / "out").exists()


def test_force_replaces_an_earlier_comparison(runs, tmp_path, capsys):
    out = tmp_path / "cmp"
    a, b, c = map(str, runs)
    assert main(["compare", a, b, "--out", str(out)]) == 0
    first = json.loads((out / "comparison.json").read_text(encoding="utf-8"))
    assert main(["compare", a, b, "--out", str(out)]) == 2  # without --force: refused
    assert (
        main(["compare", a, c, "--out", str(out), "--force", "--label", "A", "--label", "C"]) == 0
    )
    second = json.loads((out / "comparison.json").read_text(encoding="utf-8"))
    assert [r["label"] for r in first["runs"]] == ["example2", "example1_s2"]
    assert [r["label"] for r in second["runs"]] == ["A", "C"]
    assert [p.name for p in tmp_path.iterdir()] == ["cmp"]  # no temporary folder left
    capsys.readouterr()


def test_a_comparison_folder_is_not_a_run(runs, written, capsys):
    out, _, _ = written
    assert main(["compare", str(runs[0]), str(out), "--out", str(out.parent / "x")]) == 2
    err = capsys.readouterr().err
    assert "comparison's folder" in err and err.count("\n") == 1
