"""Ensembles of Example 2: B random initial conditions in one compiled, vectorised call.

    python benchmarks/ensemble.py                    # B = 10, 100, 1000; t1 = 30
    python benchmarks/ensemble.py --members 10 100 --t1 30 --out ensemble.json

Members draw x_{i,1}(0) in [-pi, pi] and x_{i,2}(0) in [-pi/2, pi/2] (the paper's ranges),
xi(0) = x(0). Each B runs in its own process: the first call (compile + run) and, with
`--second`, a second call on the same shapes (run only). Reported: seconds per member,
success rate, median final spread, steps of the slowest member.

The process runs on every core (`PJRT_NPROC` = the number of processors, `--threads` to
choose), as `mascot ensemble` does: one worker per core, each with its own batch.
"""

from __future__ import annotations

import argparse
import os
import platform
from pathlib import Path

from _child import run_child
from _files import write_json

HERE = Path(__file__).resolve().parent

WORKER = r"""
import json, resource, sys, time
import numpy as np
import mascot
B, t1, seed, second = int(sys.argv[1]), float(sys.argv[2]), int(sys.argv[3]), sys.argv[4] == "1"
sc = mascot.paper_scenario("example2", t1=t1)
n, m = sc.network.n, sc.network.m
rng = np.random.default_rng(seed)
x0 = np.stack([rng.uniform([-np.pi, -np.pi / 2], [np.pi, np.pi / 2], size=(n, m))
               for _ in range(B)])
ts = np.linspace(0.0, t1, int(round(10 * t1)) + 1)
t = time.perf_counter()
first = mascot.simulate_ensemble(sc.network, t1, x0, ts=ts, solver=sc.solver)
first_s = time.perf_counter() - t
second_s = None
if second:
    t = time.perf_counter()
    e = mascot.simulate_ensemble(sc.network, t1, x0, ts=ts, solver=sc.solver)
    second_s = time.perf_counter() - t
else:
    e = first
s = e.summary()
out = {"members": B, "t1": t1, "first_call_s": first_s, "second_call_s": second_s,
       "loop_s": e.wall_time, "success_rate": s["success_rate"],
       "final_spread_median": s["final_spread"]["q50"],
       "steps_max": int(e.steps.max()), "steps_median": float(np.median(e.steps)),
       "explicit_steps_median": float(np.median([r.stats["explicit_steps"] for r in e.members])),
       "threads": int(__import__("os").environ.get("PJRT_NPROC", "0")),
       "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}
print("RESULT " + json.dumps(out))
"""


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--members", nargs="+", type=int, default=[10, 100, 1000])
    ap.add_argument("--t1", type=float, default=30.0)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default=str(HERE / "ensemble.json"))
    ap.add_argument("--threads", type=int, default=os.cpu_count(), help="PJRT_NPROC of the runs")
    ap.add_argument("--second", action="store_true", help="time a second call as well")
    args = ap.parse_args()
    rows = []
    print(
        "| B | first call [s] | second call [s] | per member [s] | success | median final "
        "spread | steps (median / max) | explicit steps (median) | peak RSS [MB] |"
    )
    print("|---|---|---|---|---|---|---|---|---|")
    for B in args.members:
        r = run_child(
            WORKER, B, args.t1, args.seed, int(args.second), env={"PJRT_NPROC": str(args.threads)}
        )
        rows.append(r)
        best = r["second_call_s"] or r["first_call_s"]
        second = "-" if r["second_call_s"] is None else f"{r['second_call_s']:.1f}"
        print(
            f"| {B} | {r['first_call_s']:.1f} | {second} | {best / B:.3f} | "
            f"{r['success_rate']:.0%} | {r['final_spread_median']:.3g} | "
            f"{r['steps_median']:.0f} / {r['steps_max']} | {r['explicit_steps_median']:.0f} | "
            f"{r['peak_rss_mb']:.0f} |",
            flush=True,
        )
    write_json(args.out, {"machine": platform.platform(), "rows": rows})


if __name__ == "__main__":
    main()
