"""Sweeps on a Dask `LocalCluster` of 2 worker processes: the dataset, the part files and
their resumption, a run that diverges as a result, the command line on a running scheduler,
and a worker killed in the middle of a sweep."""

import json
import os
import signal
import threading
import time

import numpy as np
import pytest
from helpers import ROOT, run_cli

distributed = pytest.importorskip("distributed")

import mascot  # noqa: E402
from mascot import ScenarioError  # noqa: E402
from mascot._sweep._run import local_cluster  # noqa: E402

BASE = ROOT / "tests" / "bad_sweeps" / "base.toml"
X0 = '"initial.x0" = [{uniform = [-1.0, 1.0]}, {uniform = [0.0, 2.0]}]\n'


@pytest.fixture(scope="module")
def client():
    cluster = local_cluster(2)
    c = distributed.Client(cluster)
    yield c
    c.close()
    cluster.close()


def _write(tmp_path, body: str, name: str = "s.toml"):
    path = tmp_path / name
    path.write_text(f'scenario = "{BASE}"\n' + body)
    return path


GRID = 'members = 2\nseed = 5\n[axes]\n"design.c" = [1.0, 3.0]\n' + X0


def _parts(out):
    return {p.name: json.loads(p.read_text()) for p in (out / "parts").glob("task-*.json")}


def test_grid_with_members_and_resume(client, tmp_path):
    path, out = _write(tmp_path, GRID), tmp_path / "out"
    ds = mascot.sweep(path, client=client, out=out)
    assert ds["complete"].dims == ("design.c", "initial.x0", "member")
    assert ds["complete"].shape == (2, 2, 2) and int(ds["complete"].sum()) == 8
    assert ds["design.c"].values.tolist() == [1.0, 3.0]
    assert ds["initial.x0"].values[0] == '{"uniform": [-1.0, 1.0]}'
    for name in ("final_spread", "peak_abs_u_max", "settling_time"):
        assert ds[name].shape == (2, 2, 2)
    assert np.all(np.isfinite(ds["final_spread"].values))
    assert ds.attrs["sweep"] == path.read_text() and ds.attrs["scenario"] == BASE.read_text()
    on_disk = __import__("xarray").open_dataset(out / "sweep.nc")
    assert np.allclose(on_disk["final_spread"].values, ds["final_spread"].values)
    on_disk.close()
    info = json.loads((out / "sweep.json").read_text())
    assert info["points"] == 4 and info["runs"] == 8 and info["runs_complete"] == 8
    assert info["points_failed"] == 0 and info["failed"] == []
    assert info["structures"] == 2
    parts = _parts(out)
    points = sorted(p["point"] for c in parts.values() for p in c["points"])
    assert points == [0, 1, 2, 3]

    # a second run does nothing; after a part is lost it redoes only that part's points
    stamps = {n: (out / "parts" / n).stat().st_mtime_ns for n in parts}
    again = mascot.sweep(path, client=client, out=out)
    assert {n: (out / "parts" / n).stat().st_mtime_ns for n in parts} == stamps
    lost = sorted(parts)[-1]
    (out / "parts" / lost).unlink()
    third = mascot.sweep(path, client=client, out=out)
    assert sorted(_parts(out)) == sorted(parts)
    assert _parts(out)[lost] == parts[lost]  # the same points, the same numbers
    for n in sorted(parts)[:-1]:
        assert (out / "parts" / n).stat().st_mtime_ns == stamps[n]
    for other in (again, third):
        assert np.array_equal(other["final_spread"].values, ds["final_spread"].values)

    # a changed sweep file is refused unless forced
    path.write_text(path.read_text().replace("seed = 5", "seed = 6"))
    with pytest.raises(ScenarioError, match="different sweep file"):
        mascot.sweep(path, client=client, out=out)
    forced = mascot.sweep(path, client=client, out=out, force=True)
    assert not np.array_equal(forced["final_spread"].values, ds["final_spread"].values)


def test_divergence_is_a_result_and_latin_hypercube(client, tmp_path):
    # log(10 + x1) is NaN at t0 where x1 < -10: that point's run does not complete
    body = (
        'metrics = ["final_spread", "t_final"]\n[set]\n"agents.phi" = [["log(10 + x1)"]]\n'
        '[axes]\n"initial.x0" = [[[0.1], [0.2], [0.3]], [[-12.0], [0.2], [0.3]]]\n'
    )
    ds = mascot.sweep(_write(tmp_path, body), client=client, out=tmp_path / "div")
    assert ds["complete"].values.tolist() == [1, 0]
    assert list(ds.data_vars) == ["complete", "final_spread", "t_final"]
    info = json.loads((tmp_path / "div" / "sweep.json").read_text())
    assert info["points_with_incomplete_runs"] == 1 and info["points_failed"] == 0

    lhs = (
        "[design]\nlatin_hypercube = {samples = 2, seed = 2}\n"
        '[axes]\n"design.rho" = {range = [0.5, 2.0]}\n'
    )
    ds = mascot.sweep(_write(tmp_path, lhs, "lhs.toml"), client=client)
    assert ds["complete"].dims == ("point",) and ds["complete"].values.tolist() == [1, 1]
    assert ds["design.rho"].dims == ("point",)
    assert sorted(np.floor((ds["design.rho"].values - 0.5) / 0.75)) == [0, 1]


def test_cli_on_a_running_scheduler(client, tmp_path, capsys):
    path, out = _write(tmp_path, GRID), tmp_path / "cli"
    address = client.scheduler.address
    argv = ["sweep", path, "--out", out, "--scheduler", address, "--best", "final_spread"]
    code, _, err = run_cli([*argv, "--report"], capsys)
    assert code == 0, err
    page = (out / "report.html").read_text()
    assert "8 of 8" in page and "design.c" in page and "final_spread" in page
    assert "data:image/png;base64," in page and "http" not in page.replace("http-equiv", "")
    assert "dashboard: " in err
    assert "points 4/4 done, 0 failed" in err
    assert "8 of 8 runs completed" in err
    best = [line for line in err.splitlines() if line.startswith("best by final_spread: ")]
    assert len(best) == 1 and "design.c = " in best[0]
    assert (out / "map_design_c__initial_x0.png").stat().st_size > 0
    assert (out / "sweep.nc").exists() and (out / "sweep.json").exists()
    # a changed file on the same folder: one line, exit 2, nothing rewritten
    before = sorted(p.name for p in out.rglob("*"))
    path.write_text(path.read_text().replace("seed = 5", "seed = 9"))
    code, _, err = run_cli(argv, capsys)
    assert code == 2 and err.count("\n") == 1 and "--force" in err
    assert sorted(p.name for p in out.rglob("*")) == before
    code, _, err = run_cli(argv[:-2] + ["--best", "speed"], capsys)
    assert code == 2 and "--best speed: not a kept metric" in err


def test_a_killed_worker_is_survived(tmp_path):
    body = (
        "points_per_task = 1\nmembers = 24\n[set]\nt1 = 1.0\n[axes]\n"
        '"initial.x0" = ['
        + ", ".join(f"{{uniform = [-1.0, {1 + k / 4}]}}" for k in range(8))
        + "]\n"
    )
    path, out = _write(tmp_path, body), tmp_path / "kill"
    cluster = local_cluster(2)
    c = distributed.Client(cluster)
    try:
        done = {}
        runner = threading.Thread(
            target=lambda: done.update(ds=mascot.sweep(path, client=c, out=out)), daemon=True
        )
        runner.start()
        deadline = time.monotonic() + 240
        while not any((out / "parts").glob("task-*.json")) if (out / "parts").exists() else True:
            assert time.monotonic() < deadline, "no task finished"
            time.sleep(0.02)
        busy = [w for w, keys in c.processing().items() if keys]
        victim = (busy or list(c.scheduler_info()["workers"]))[0]
        pid = c.run(os.getpid, workers=[victim])[victim]
        written_at_kill = len(list((out / "parts").glob("task-*.json")))
        os.kill(pid, signal.SIGKILL)
        runner.join(timeout=300)
        assert not runner.is_alive()
    finally:
        c.close()
        cluster.close()
    assert written_at_kill < 8  # the worker died in the middle of the sweep
    parts = _parts(out)
    assert len(parts) == 8
    points = [p["point"] for content in parts.values() for p in content["points"]]
    assert sorted(points) == list(range(8))  # every point exactly once: none lost or doubled
    ds = done["ds"]
    assert int(ds["complete"].sum()) == 8 * 24
    info = json.loads((out / "sweep.json").read_text())
    assert info["points_failed"] == 0 and info["runs_complete"] == 8 * 24
