"""Example 1 under practical conditions: the warm cost of a 100 Hz sampled controller and the
rudder limits against the ideal loop, side by side in one process.

    python benchmarks/practice.py                # 5 warm runs of each, t1 = 30
    python benchmarks/practice.py --reps 3 --out practice.json

Cases (Example 1 S1, five Norrbin vessels, the file's solver and tolerances):

- `paper`: the file's initial values. `ideal` is the paper's loop; `100 Hz + rudder` samples
  the controller every 0.01 s and drives a steering gear of +-35 deg and 65 deg / 28 s
  (time constant 1 s).
- `small`: the file's initial values scaled by 0.03 (courses within +-2.7 deg, `xi(0) = x(0)`),
  a run that completes under limits: `ideal` against `100 Hz + 35 deg` (the magnitude limit
  alone) and `100 Hz + rudder`.

Each variant is compiled by a first call, then timed over `--reps` calls, the variants
interleaved; reported are the median warm time, the ratio to `ideal` of the same case, the time
reached, the steps and the samples taken.
"""

from __future__ import annotations

import argparse
import platform
import statistics
import time
from pathlib import Path

import numpy as np
from _files import write_json

import mascot

HERE = Path(__file__).resolve().parent
LIMIT = float(np.deg2rad(35.0))
RATE = float(np.deg2rad(65.0 / 28.0))


def variants():
    sampled = mascot.SampledControl(0.01)
    rudder = mascot.Actuator(limit=LIMIT, rate=RATE, time_constant=1.0)
    return {
        "paper": {"ideal": {}, "100 Hz + rudder": {"control": sampled, "actuator": rudder}},
        "small": {
            "ideal": {},
            "100 Hz + 35 deg": {"control": sampled, "actuator": mascot.Actuator(limit=LIMIT)},
            "100 Hz + rudder": {"control": sampled, "actuator": rudder},
        },
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--reps", type=int, default=5)
    ap.add_argument("--t1", type=float, default=30.0)
    ap.add_argument("--out", type=Path, default=HERE / "practice.json")
    args = ap.parse_args()
    sc = mascot.paper_scenario("example1_s1")
    starts = {"paper": (sc.x0, sc.xi0), "small": (0.03 * sc.x0, 0.03 * sc.x0)}
    rows = []
    for case, table in variants().items():
        x0, xi0 = starts[case]

        def call(kw, x0=x0, xi0=xi0):
            t = time.perf_counter()
            r = mascot.simulate(
                sc.network, args.t1, x0, xi0=xi0, solver=sc.solver, throw=False, **kw
            )
            return time.perf_counter() - t, r

        first = {name: call(kw) for name, kw in table.items()}
        warm = {name: [] for name in table}
        for _ in range(args.reps):
            for name, kw in table.items():
                warm[name].append(call(kw)[0])
        base = statistics.median(warm["ideal"])
        for name, kw in table.items():
            r = first[name][1]
            med = statistics.median(warm[name])
            period = kw["control"].period if "control" in kw else None
            rows.append(
                {
                    "case": case,
                    "variant": name,
                    "first_call_s": first[name][0],
                    "warm_s": med,
                    "warm_runs_s": warm[name],
                    "ratio_to_ideal": med / base,
                    "t_final": r.t_final,
                    "complete": r.complete,
                    "steps": r.stats["steps"],
                    "samples": None if period is None else int(r.t_final / period) + 1,
                    "final_spread": float(r.spread[-1]) if r.ts.size else None,
                    "peak_abs_u_max": float(np.max(r.peak_u)),
                }
            )
    print("| case | variant | warm (s) | / ideal | reached t (s) | steps | samples | peak abs u |")
    print("|---|---|---|---|---|---|---|---|")
    for row in rows:
        print(
            f"| {row['case']} | {row['variant']} | {row['warm_s']:.3f} | "
            f"{row['ratio_to_ideal']:.2f} | {row['t_final']:.3g} | {row['steps']} | "
            f"{row['samples'] or '-'} | {row['peak_abs_u_max']:.3g} |"
        )
    write_json(
        args.out,
        {
            "machine": {"platform": platform.platform(), "python": platform.python_version()},
            "mascot": mascot.__version__,
            "t1": args.t1,
            "reps": args.reps,
            "rows": rows,
        },
    )


if __name__ == "__main__":
    main()
