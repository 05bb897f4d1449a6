"""Ensembles of Example 2: B random initial conditions in one compiled, vectorised call.

    python benchmarks/ensemble.py                    # B = 10, 100, 1000; t1 = 30
    python benchmarks/ensemble.py --members 10 100 --t1 30 --out ensemble.json

Members draw x_{i,1}(0) in [-pi, pi] and x_{i,2}(0) in [-pi/2, pi/2] (the paper's ranges),
xi(0) = x(0). Each B runs in its own process: the first call (compile + run) and a second call
on the same shapes (run only). Reported: seconds per member, success rate, median final spread,
steps of the slowest member.
"""

from __future__ import annotations

import argparse
import json
import platform
from pathlib import Path

from _child import run_child

HERE = Path(__file__).resolve().parent

WORKER = r"""
import json, resource, sys, time
import numpy as np
import mascot
B, t1, seed = int(sys.argv[1]), float(sys.argv[2]), int(sys.argv[3])
sc = mascot.paper_scenario("example2", t1=t1)
n, m = sc.network.n, sc.network.m
rng = np.random.default_rng(seed)
x0 = np.stack([rng.uniform([-np.pi, -np.pi / 2], [np.pi, np.pi / 2], size=(n, m))
               for _ in range(B)])
ts = np.linspace(0.0, t1, int(round(10 * t1)) + 1)
t = time.perf_counter()
first = mascot.simulate_ensemble(sc.network, t1, x0, ts=ts, solver=sc.solver)
first_s = time.perf_counter() - t
t = time.perf_counter()
e = mascot.simulate_ensemble(sc.network, t1, x0, ts=ts, solver=sc.solver)
second_s = time.perf_counter() - t
s = e.summary()
out = {"members": B, "t1": t1, "first_call_s": first_s, "second_call_s": second_s,
       "loop_s": e.wall_time, "success_rate": s["success_rate"],
       "final_spread_median": s["final_spread"]["q50"],
       "steps_max": int(e.steps.max()), "steps_median": float(np.median(e.steps)),
       "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}
print("RESULT " + json.dumps(out))
"""


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--members", nargs="+", type=int, default=[10, 100, 1000])
    ap.add_argument("--t1", type=float, default=30.0)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default=str(HERE / "ensemble.json"))
    args = ap.parse_args()
    rows = []
    print(
        "| B | first call [s] | second call [s] | per member [s] | success | median final "
        "spread | steps (median / max) | peak RSS [MB] |"
    )
    print("|---|---|---|---|---|---|---|---|")
    for B in args.members:
        r = run_child(WORKER, B, args.t1, args.seed)
        rows.append(r)
        print(
            f"| {B} | {r['first_call_s']:.1f} | {r['second_call_s']:.1f} | "
            f"{r['second_call_s'] / B:.3f} | {r['success_rate']:.0%} | "
            f"{r['final_spread_median']:.3g} | {r['steps_median']:.0f} / {r['steps_max']} | "
            f"{r['peak_rss_mb']:.0f} |",
            flush=True,
        )
    Path(args.out).write_text(json.dumps({"machine": platform.platform(), "rows": rows}, indent=2))


if __name__ == "__main__":
    main()
