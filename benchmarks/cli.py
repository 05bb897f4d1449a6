"""Cold runs of the command line: `mascot reproduce --cases CASE` in a new process, as a user
types it, with an empty compile cache.

    python benchmarks/cli.py                        # the paper cases, 5 runs each
    python benchmarks/cli.py --cases example2 --runs 3 --out cli.json

Each run is a new `python -c` process that calls the command's entry point
(`mascot._cli`) with `MASCOT_CACHE_DIR` set to a new, empty folder and `--out` to a new
folder; the time runs
from starting the process to its exit (Python's start-up, the imports, building, compiling,
the run, the netCDF file and the figures). A run that exits with an error or leaves no
results stops the benchmark. Then the same command once more on the filled cache
(`cached`: what a user's second run costs). Reported: the median and every run.
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from _files import write_json

HERE = Path(__file__).resolve().parent
CASES = ("example1_s1", "example1_s2", "example2")
COMMAND = "import sys; from mascot._cli import entry; sys.argv[0] = 'mascot'; sys.exit(entry())"


def one_run(case: str, cache: Path, out: Path) -> float:
    """Seconds from the start of `mascot reproduce --cases case` to its exit."""
    env = {**os.environ, "MASCOT_CACHE_DIR": str(cache)}
    argv = [sys.executable, "-c", COMMAND, "reproduce", "--cases", case, "--out", str(out)]
    start = time.perf_counter()
    proc = subprocess.run(argv, env=env, capture_output=True, text=True)
    seconds = time.perf_counter() - start
    if proc.returncode != 0 or not (out / case).is_dir():
        raise SystemExit(
            f"mascot reproduce --cases {case} failed (exit code {proc.returncode}):\n"
            f"{proc.stderr[-2000:]}"
        )
    return seconds


def measure(case: str, runs: int) -> dict:
    cold = []
    with tempfile.TemporaryDirectory(prefix="mascot-cli-") as tmp:
        for k in range(runs):
            cache = Path(tmp, f"cache{k}")  # a new, empty compile cache each time
            cold.append(one_run(case, cache, Path(tmp, f"out{k}")))
        cached = one_run(case, Path(tmp, f"cache{runs - 1}"), Path(tmp, "out_cached"))
    return {
        "case": case,
        "cold_median_s": statistics.median(cold),
        "cold_runs_s": cold,
        "cached_s": cached,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", nargs="+", choices=CASES, default=list(CASES))
    ap.add_argument("--runs", type=int, default=5, help="cold runs per case (median)")
    ap.add_argument("--out", default=str(HERE / "cli.json"))
    args = ap.parse_args()
    if args.runs < 1:
        ap.error(f"--runs must be at least 1, got {args.runs}")
    print("| case | cold (median) | cold runs | second run, filled cache |")
    print("|---|---|---|---|")
    rows = []
    for case in args.cases:
        r = measure(case, args.runs)
        rows.append(r)
        runs = ", ".join(f"{s:.2f}" for s in r["cold_runs_s"])
        cold, cached = r["cold_median_s"], r["cached_s"]
        print(f"| {case} | {cold:.2f} s | {runs} | {cached:.2f} s |", flush=True)
    out = {
        "command": "python benchmarks/cli.py " + " ".join(sys.argv[1:]),
        "machine": platform.platform(),
        "processors": os.cpu_count(),
        "python": platform.python_version(),
        "rows": rows,
    }
    write_json(args.out, out)
    print(f"written to {args.out}")


if __name__ == "__main__":
    main()
