"""A sweep of N points of Example 2 on a 2-worker `LocalCluster` against `mascot ensemble` of
N members, side by side.

    python benchmarks/sweep.py --points 2000            # t1 = 30
    python benchmarks/sweep.py --points 200 --t1 30 --out sweep.json

The sweep: a Latin hypercube of N points over agent 1's initial state, x_{1,1}(0) in
[-pi, pi] and x_{1,2}(0) in [-pi/2, pi/2] (the other agents at the paper's values); every
point is one run. All points share one structure, so each task is one batched ensemble.
The ensemble: `mascot ensemble` of N members drawing every agent's x(0) in the same ranges.
Both run on every core and include their start (processes, JAX, compilation or the
compilation cache, writing).

Reported: wall time and time per point of each, their ratio; from Dask's task stream the
time the workers spent in tasks, and the rest of `workers x wall` (scheduling, transfers,
starting the cluster, validation and writing: the sweep's overhead) as its share; the peak
resident memory of each worker process; the size of the results per point; and the tasks
per second the scheduler sustains for empty tasks.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from _files import write_json

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
PI_X0 = [[3.14159265, -1.57079633], [-0.62831853, -1.04719755], [-3.14159265, 0.78539816],
         [-1.57079633, 0.62831853], [0.52359878, 0.52359878]]  # fmt: skip


def sweep_file(folder: Path, points: int, t1: float) -> Path:
    base = (ROOT / "scenarios" / "example2.toml").resolve()
    path = folder / "bench_sweep.toml"
    path.write_text(
        f'scenario = "{base}"\nmetrics = ["final_spread", "peak_abs_u_max"]\n'
        f'[set]\nt1 = {t1}\n"initial.x0" = {json.dumps(PI_X0)}\n'
        f"[design]\nlatin_hypercube = {{samples = {points}, seed = 1}}\n"
        '[axes]\n"initial.x0[0][0]" = {range = [-3.14159265, 3.14159265]}\n'
        '"initial.x0[0][1]" = {range = [-1.57079633, 1.57079633]}\n'
    )
    return path


def ensemble_file(folder: Path, t1: float) -> Path:
    text = (ROOT / "scenarios" / "example2.toml").read_text()
    lines = [
        line
        if not line.startswith("x0 =")
        else "x0 = { uniform = [[-3.14159265, 3.14159265], [-1.57079633, 1.57079633]] }"
        for line in text.splitlines()
    ]
    text = "\n".join(lines).replace("t1 = 30.0", f"t1 = {t1}")
    path = folder / "bench_ensemble.toml"
    path.write_text(text + "\n")
    return path


def run_ensemble(folder: Path, points: int, t1: float) -> dict:
    scenario = ensemble_file(folder, t1)
    cmd = [sys.executable, "-m", "mascot._cli", "ensemble", str(scenario), "--members", str(points),
           "--out", str(folder / "ens"), "--quiet"]  # fmt: skip
    start = time.perf_counter()
    done = subprocess.run(cmd, capture_output=True, text=True)
    wall = time.perf_counter() - start
    if done.returncode not in (0, 3):
        raise SystemExit(f"mascot ensemble failed: {done.stderr.strip()}")
    summary = json.loads((folder / "ens" / "metrics.json").read_text())
    return {"wall_s": wall, "per_point_s": wall / points, "success_rate": summary["success_rate"]}


def run_sweep(folder: Path, points: int, t1: float, workers: int) -> dict:
    import distributed

    import mascot
    from mascot._sweep._run import local_cluster
    from mascot._sweep._spec import load_sweep

    start = time.perf_counter()
    cluster = local_cluster(workers)
    client = distributed.Client(cluster)
    started = time.perf_counter() - start
    t = time.perf_counter()
    spec = load_sweep(sweep_file(folder, points, t1))
    validate_s = time.perf_counter() - t
    with distributed.get_task_stream(client) as stream:
        ds = mascot.sweep(spec, client=client, out=folder / "sweep")
    busy = sum(
        s["stop"] - s["start"]
        for task in stream.data
        for s in task["startstops"]
        if s["action"] == "compute"
    )
    tasks = len(stream.data)

    def peak_rss_mb() -> float:
        import resource

        return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024

    peaks = client.run(peak_rss_mb)
    # the scheduler's rate for empty tasks
    n_empty = 2000
    t = time.perf_counter()
    futs = client.map(lambda k: k, range(n_empty), pure=False)
    client.gather(futs)
    empty_rate = n_empty / (time.perf_counter() - t)
    client.close()
    cluster.close()
    wall = time.perf_counter() - start
    parts = list((folder / "sweep" / "parts").glob("task-*.json"))
    part_bytes = sum(p.stat().st_size for p in parts)
    complete = int(ds["complete"].sum())
    return {
        "wall_s": wall,
        "per_point_s": wall / points,
        "cluster_start_s": started,
        "validation_s": validate_s,
        "tasks": tasks,
        "points_per_task": points / max(tasks, 1),
        "worker_task_s": busy,
        "overhead_share": 1 - busy / (workers * wall),
        "peak_rss_mb_per_worker": sorted(peaks.values()),
        "success_rate": complete / points,
        "result_bytes_per_point": part_bytes / points,
        "netcdf_bytes": (folder / "sweep" / "sweep.nc").stat().st_size,
        "scheduler_empty_tasks_per_s": empty_rate,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--points", type=int, default=2000)
    ap.add_argument("--t1", type=float, default=30.0)
    ap.add_argument("--workers", type=int, default=os.cpu_count())
    ap.add_argument("--out", default=str(HERE / "sweep.json"))
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        sweep = run_sweep(folder, args.points, args.t1, args.workers)
        ensemble = run_ensemble(folder, args.points, args.t1)
    result = {
        "points": args.points,
        "t1": args.t1,
        "workers": args.workers,
        "machine": f"{platform.system()} {platform.machine()}, {os.cpu_count()} cores",
        "sweep": sweep,
        "ensemble": ensemble,
        "ratio_sweep_to_ensemble": sweep["wall_s"] / ensemble["wall_s"],
    }
    print(json.dumps(result, indent=2))
    write_json(args.out, result)


if __name__ == "__main__":
    main()
