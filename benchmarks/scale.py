"""Cost against network size: random rooted-free digraphs of Example-2 agents (m = 2).

    python benchmarks/scale.py                       # n = 100, 1000, 10000; t1 = 10
    python benchmarks/scale.py --sizes 100 1000 --t1 5 --out scale.json
    python benchmarks/scale.py --method multirate    # mascot.Multirate instead of AutoSwitch

Every size runs in its own process: build the scenario, one short run on the same output grid
(compiles), then the full run. Reported: time per simulated second, steps, compile time, peak
resident memory of the process, and the fitted exponent of (time per step) and (time per
simulated second) against n. Agents have pseudo-random per-agent parameters (functions of the
index i with incommensurate frequencies) and random initial values.

The workers run on every core (`PJRT_NPROC` = the number of processors, `--threads` to
choose): mascot's default of one thread suits small networks, and large ones gain from
every core.
"""

from __future__ import annotations

import argparse
import os
import platform
from pathlib import Path

import numpy as np
from _child import run_child
from _files import write_json

HERE = Path(__file__).resolve().parent

WORKER = r"""
import json, resource, sys, time
import numpy as np
import mascot
n, t1, seed, method = int(sys.argv[1]), float(sys.argv[2]), int(sys.argv[3]), sys.argv[4]
spec = mascot._cases.random_example2_spec(n, t1=t1, seed=seed)
spec["solver"] = {"method": method}
t = time.perf_counter()
sc = mascot.scenario_from_dict(spec, source="<scale>")
build = time.perf_counter() - t
t = time.perf_counter()
short = mascot.simulate(sc.network, t1 * 1e-4, sc.x0, ts=np.linspace(0, t1 * 1e-4, 21),
                        solver=sc.solver, throw=False)
compile_s = time.perf_counter() - t
r = sc.simulate(throw=False)
out = {
    "n": n, "t1": t1, "build_s": build, "compile_s": compile_s,
    "run_s": r.stats["wall_time_s"], "steps": r.stats["accepted_steps"],
    "rejected": r.stats["rejected_steps"], "complete": r.complete,
    "initial_spread": float(r.spread[0]), "final_spread": float(r.spread[-1]),
    "method": method, "agent_steps": r.stats.get("agent_steps", r.stats["accepted_steps"] * n),
    "largest_part": r.stats.get("largest_part"),
    "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
}
print("RESULT " + json.dumps(out))
"""


def slope(x, y) -> float:
    return float(np.polyfit(np.log(x), np.log(y), 1)[0])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", nargs="+", type=int, default=[100, 1000, 10000])
    ap.add_argument("--t1", type=float, default=10.0)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--timeout", type=float, default=1800.0)
    ap.add_argument("--out", default=str(HERE / "scale.json"))
    ap.add_argument("--threads", type=int, default=os.cpu_count() or 1)
    ap.add_argument("--method", choices=["auto", "multirate"], default="auto")
    args = ap.parse_args()
    rows = []
    print(
        "| n | build [s] | compile [s] | run [s] | per simulated s [s] | steps | us/agent-step "
        "| peak RSS [MB] | spread 0 -> t1 |"
    )
    print("|---|---|---|---|---|---|---|---|---|")
    for n in args.sizes:
        r = run_child(
            WORKER,
            n,
            args.t1,
            args.seed,
            args.method,
            timeout=args.timeout,
            env={"PJRT_NPROC": str(args.threads)},
        )
        r["per_sim_second_s"] = r["run_s"] / args.t1
        # per agent-step: a multirate run's steps differ between agents
        r["us_per_step_per_agent"] = 1e6 * r["run_s"] / r["agent_steps"]
        rows.append(r)
        print(
            f"| {n} | {r['build_s']:.1f} | {r['compile_s']:.1f} | {r['run_s']:.1f} | "
            f"{r['per_sim_second_s']:.2f} | {r['steps']} | {r['us_per_step_per_agent']:.2f} | "
            f"{r['peak_rss_mb']:.0f} | {r['initial_spread']:.2f} -> {r['final_spread']:.3g} |",
            flush=True,
        )
    result = {
        "machine": platform.platform(),
        "processor": platform.processor(),
        "threads": args.threads,
        "rows": rows,
    }
    if len(rows) >= 2:
        ns = [r["n"] for r in rows]
        result["exponent_per_sim_second"] = slope(ns, [r["per_sim_second_s"] for r in rows])
        result["exponent_per_step"] = slope(ns, [r["run_s"] / r["steps"] for r in rows])
        print(
            f"fitted exponent of cost against n: {result['exponent_per_sim_second']:.2f} per "
            f"simulated second, {result['exponent_per_step']:.2f} per step"
        )
    write_json(args.out, result)


if __name__ == "__main__":
    main()
