"""mascot against the integrators a user would pick instead.

    python benchmarks/run.py [--quick] [--cases ex1_s1 ex2_30 ...] [--out benchmarks/results.json]

For every case: a reference solution (SciPy Radau, rtol 1e-10, atol 1e-12, cached under
`benchmarks/.cache/`); mascot cold (a fresh `python -c` process: import, compile, run) and
warm (the same call again in that process); then SciPy `solve_ivp` BDF and LSODA on a NumPy
right-hand side and diffrax Tsit5 and Kvaerno5 on the same field in `jax.numpy`
(`benchmarks/baselines.py`, on `benchmarks/references/`). Each baseline is tuned to be at least
as accurate as mascot: the loosest rtol of the ladder (atol = rtol * 1e-3) whose max error of
`x_{i,1}` on the 0.05 s grid is at most mascot's. Wall times are medians (5 runs; 1 run where
a run takes over 30 s, fewer where the runs so far took over 150 s). A run past `--cap` seconds
is stopped and reported as a timeout. Prints a table and writes JSON with the machine's description.

Every measurement runs in its own process, one at a time.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import platform
import shutil
import signal
import statistics
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from benchmarks._files import write_json  # noqa: E402
from benchmarks.cases import CASES, scenario_source  # noqa: E402

CACHE = HERE / ".cache"
WORKER = HERE / "_worker.py"
REF_RTOL, REF_ATOL = 1e-10, 1e-12
QUICK_REF_RTOL, QUICK_REF_ATOL = 1e-8, 1e-10  # --quick is a smoke run
LADDER = (1e-6, 1e-7, 1e-8, 1e-9, 1e-10, 1e-11)
ATOL_RATIO = 1e-3  # mascot's default: rtol 1e-6, atol 1e-9
BASELINES = ("scipy-BDF", "scipy-LSODA", "diffrax-Tsit5", "diffrax-Kvaerno5")
MAX_STEPS = 20_000_000

MASCOT_PROGRAM = """\
import time
_t0 = time.perf_counter()
import mascot
_t_import = time.perf_counter() - _t0
{scenario}
result = sc.simulate(throw=False)
_cold = time.perf_counter() - _t0
import sys
sys.path.insert(0, {root!r})
from benchmarks._worker import mascot_finish
mascot_finish(sc, result, _cold, _t_import, {job!r})
"""


# ---------------------------------------------------------------------------------------------
# processes
# ---------------------------------------------------------------------------------------------


_SNAPSHOT: list[Path] = []  # a frozen copy of the mascot package, for the whole run


def snapshot_mascot() -> Path:
    """Copy the mascot package aside so that every process of this run measures the same code
    (the package may be edited while a long run goes on)."""
    snap = CACHE / f"mascot_snapshot_{os.getpid()}"
    if snap.exists():
        shutil.rmtree(snap)
    shutil.copytree(ROOT / "mascot", snap / "mascot", ignore=shutil.ignore_patterns("__pycache__"))
    _SNAPSHOT.append(snap)
    sys.path.insert(0, str(snap))
    return snap


def _env():
    env = dict(os.environ)
    paths = [str(p) for p in _SNAPSHOT] + [str(ROOT)]
    if env.get("PYTHONPATH"):
        paths.append(env["PYTHONPATH"])
    env["PYTHONPATH"] = os.pathsep.join(paths)
    return env


def _source_info() -> dict:
    """The revision measured: git HEAD, whether mascot/ differs from it, and a hash of the
    package sources as copied."""
    info = {}
    try:
        info["git_head"] = subprocess.run(
            ["git", "rev-parse", "HEAD"], cwd=ROOT, text=True, capture_output=True, check=True
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "status", "--porcelain", "mascot"],
            cwd=ROOT,
            text=True,
            capture_output=True,
            check=True,
        ).stdout.strip()
        info["mascot_uncommitted_changes"] = bool(dirty)
    except (OSError, subprocess.CalledProcessError):
        pass
    h = hashlib.sha256()
    base = _SNAPSHOT[0] if _SNAPSHOT else ROOT
    for f in sorted((base / "mascot").rglob("*.py")):
        h.update(f.read_bytes())
    info["mascot_source_sha256"] = h.hexdigest()[:16]
    return info


_JOB_ID = [0]


def run_process(argv, state_path: Path, cap: float, log_path: Path, startup_cap: float) -> dict:
    """Run `argv`; stop it when a phase it reports runs past `cap` seconds (or it reports
    nothing for `startup_cap` seconds). Returns its last reported state."""
    if state_path.exists():
        state_path.unlink()
    start = time.time()
    with open(log_path, "w") as log:
        proc = subprocess.Popen(
            argv,
            stdout=log,
            stderr=subprocess.STDOUT,
            env=_env(),
            # the working directory leads sys.path for `python -c`: the frozen copy's folder
            cwd=str(_SNAPSHOT[0] if _SNAPSHOT else ROOT),
            start_new_session=True,
        )
        timed_out = None
        while proc.poll() is None:
            time.sleep(0.5)
            st = _read(state_path)
            now = time.time()
            if st is None or "phase_started" not in st:
                if now - start > startup_cap:
                    timed_out = "startup"
            elif st.get("phase") and now - st["phase_started"] > cap:
                timed_out = st["phase"]
            if timed_out:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait()
                break
    st = _read(state_path) or {"runs": []}
    st["process_wall_s"] = time.time() - start
    if timed_out:
        st["status"] = "timeout"
        st["timeout_phase"] = timed_out
        st["cap_s"] = cap if timed_out != "startup" else startup_cap
    elif proc.returncode != 0 and st.get("status") in (None, "running"):
        st["status"] = "error"
        st["error_text"] = log_path.read_text()[-2000:]
    return st


def _read(path: Path):
    try:
        return json.loads(path.read_text())
    except (FileNotFoundError, json.JSONDecodeError):
        return None


def run_worker(job: dict, cap: float, startup_cap: float = 600.0) -> dict:
    _JOB_ID[0] += 1
    jobs = CACHE / "jobs"
    jobs.mkdir(parents=True, exist_ok=True)
    tag = f"{os.getpid()}_{_JOB_ID[0]:03d}_{job['kind']}"
    job = dict(job, state=str(jobs / f"{tag}.state.json"))
    path = jobs / f"{tag}.job.json"
    path.write_text(json.dumps(job))
    return run_process(
        [sys.executable, str(WORKER), str(path)],
        Path(job["state"]),
        cap,
        jobs / f"{tag}.log",
        startup_cap,
    )


# ---------------------------------------------------------------------------------------------
# measurements
# ---------------------------------------------------------------------------------------------


def reference(case, quick: bool, log) -> dict:
    """The cached reference (computed when missing)."""
    from benchmarks import baselines
    from benchmarks.cases import build_scenario, grid, problem_hash

    t1 = case.horizon(quick)
    rtol, atol = (QUICK_REF_RTOL, QUICK_REF_ATOL) if quick else (REF_RTOL, REF_ATOL)
    P = baselines.problem_from_scenario(build_scenario(case, t1))
    CACHE.mkdir(parents=True, exist_ok=True)
    npts = grid(t1).size
    out = CACHE / f"ref_{case.key}_t{t1:g}_{npts}_{problem_hash(P)}_{rtol:g}.npz"
    meta_path = out.with_suffix(".json")
    if out.exists() and meta_path.exists():
        meta = json.loads(meta_path.read_text())
        meta["cached"] = True
        return meta
    log(f"  reference: SciPy Radau rtol {rtol:g} (cached afterwards) ...")
    job = {
        "kind": "reference",
        "case": case.key,
        "quick": quick,
        "rtol": rtol,
        "atol": atol,
        "out": str(out),
    }
    st = run_worker(job, cap=3 * 3600)
    if st.get("status") != "done":
        log(
            f"  Radau reference failed ({st.get('status')}: {st.get('error_text', '')[:200]}); "
            "falling back to mascot at rtol 1e-10"
        )
        job["kind"] = "reference_mascot"
        st = run_worker(job, cap=3 * 3600)
        if st.get("status") != "done":
            raise RuntimeError(f"no reference for {case.key}: {st}")
    meta = {
        k: st.get(k) for k in ("method", "rtol", "atol", "wall", "nfev", "njev", "nlu", "steps")
    }
    meta["path"] = str(out)
    meta_path.write_text(json.dumps(meta))
    meta["cached"] = False
    return meta


def mascot_runs(
    case, quick: bool, ref_path: str, cold_runs: int, warm_runs: int, cap: float, log
) -> dict:
    t1 = case.horizon(quick)
    colds, imports, first = [], [], None
    jobs = CACHE / "jobs"
    jobs.mkdir(parents=True, exist_ok=True)
    for k in range(cold_runs):
        _JOB_ID[0] += 1
        tag = f"{os.getpid()}_{_JOB_ID[0]:03d}_mascot"
        job = {
            "case": case.key,
            "ref": ref_path,
            "warm_runs": warm_runs if k == 0 else 0,
            "state": str(jobs / f"{tag}.state.json"),
        }
        prog = MASCOT_PROGRAM.format(scenario=scenario_source(case, t1), root=str(ROOT), job=job)
        st = run_process(
            [sys.executable, "-c", prog],
            Path(job["state"]),
            cap,
            jobs / f"{tag}.log",
            startup_cap=cap,
        )
        if st.get("status") != "done":
            log(f"  mascot cold run {k + 1}: {st.get('status')} {st.get('error_text', '')[-300:]}")
            if first is None:
                return {"status": st.get("status"), "detail": st}
            break
        colds.append(st["cold_s"])
        imports.append(st["import_s"])
        if first is None:
            first = st
        log(f"  mascot cold run {k + 1}/{cold_runs}: {st['cold_s']:.2f} s")
    warm = first.get("warm_runs", [])
    out = {
        "status": "done" if first["complete"] else "incomplete",
        "message": first["message"],
        "settings": "{label} rtol {rtol:g} atol {atol:g}".format(**first["solver"]),
        "rtol": first["solver"]["rtol"],
        "atol": first["solver"]["atol"],
        "error": first["error"],
        "stats": first["stats"],
        "cold_runs_s": colds,
        "cold_median_s": statistics.median(colds),
        "import_median_s": statistics.median(imports),
        "warm_runs_s": warm,
        "warm_median_s": statistics.median(warm) if warm else None,
    }
    if warm:
        out["compile_s"] = out["cold_median_s"] - out["warm_median_s"]
    return out


def baseline_runs(
    case, quick: bool, ref_path: str, name: str, target, reps: int, cap: float, ladder
) -> dict:
    family, method = name.split("-")
    job = {
        "case": case.key,
        "quick": quick,
        "ref": ref_path,
        "target": target,
        "reps": reps,
        "ladder": list(ladder),
        "atol_ratio": ATOL_RATIO,
    }
    if family == "scipy":
        job.update(kind="scipy", method=method)
    else:
        job.update(kind="diffrax", solver=method, max_steps=MAX_STEPS)
    st = run_worker(job, cap=cap)
    out = {
        "method": name,
        "status": st.get("status"),
        "tries": st.get("tries", []),
        "options": st.get("options", {}),
        "compile_s": st.get("compile_s"),
        "setup_s": st.get("setup_s"),
    }
    for key in ("timeout_phase", "cap_s", "error_text"):
        if key in st:
            out[key] = st[key]
    chosen = st.get("chosen")
    if chosen:
        runs = st.get("runs") or [chosen["wall"]]
        out.update(chosen=chosen, runs_s=runs, median_s=statistics.median(runs))
    return out


def compile_by_order(quick: bool, cap: float, log) -> list[dict]:
    rows = []
    for m in (1, 2) if quick else (1, 2, 3, 4):
        st = run_worker({"kind": "compile_order", "m": m, "t1": 0.5 if quick else 1.0}, cap=cap)
        row = {
            "m": m,
            "n": 3,
            "status": st.get("status"),
            "import_s": st.get("import_s"),
            "first_s": (st.get("runs") or [None])[0],
            "later_s": (st.get("runs") or [None])[1:],
            "compile_s": st.get("compile_s"),
            "steps": st.get("steps"),
        }
        if row["status"] == "timeout":
            row["cap_s"] = st.get("cap_s")
        rows.append(row)
        c = row["compile_s"]
        log(f"  m = {m}: compile {c:.1f} s" if c is not None else f"  m = {m}: {row['status']}")
    return rows


# ---------------------------------------------------------------------------------------------
# reporting
# ---------------------------------------------------------------------------------------------


def machine() -> dict:
    import jax
    import numpy
    import scipy

    info = {
        "python": platform.python_version(),
        "platform": platform.platform(),
        "cores": os.cpu_count(),
        "jax": jax.__version__,
        "numpy": numpy.__version__,
        "scipy": scipy.__version__,
        "jax_backend": jax.default_backend(),
    }
    for mod in ("jaxlib", "diffrax", "equinox", "sympy"):
        try:
            info[mod] = __import__(mod).__version__
        except Exception:  # pragma: no cover - optional
            info[mod] = None
    try:
        import mascot

        info["mascot"] = mascot.__version__
    except Exception:  # pragma: no cover
        info["mascot"] = None
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                info["cpu"] = line.split(":", 1)[1].strip()
                break
    except OSError:
        info["cpu"] = platform.processor()
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemTotal"):
                info["memory_gib"] = round(int(line.split()[1]) / 2**20, 1)
    except OSError:
        pass
    return info


def _fmt_s(v) -> str:
    if v is None:
        return "-"
    return f"{v:.3g}" if v < 10 else f"{v:.1f}"


def _fmt_e(v) -> str:
    return "-" if v is None else f"{v:.1e}"


def _fmt_n(v) -> str:
    return "-" if v is None else f"{int(v):,}"


def table_rows(results: dict) -> list[list[str]]:
    rows = []
    for key, res in results["cases"].items():
        label = CASES[key].label if not results["quick"] else f"{key} (t1 = {res['t1']:g})"
        m = res["mascot"]
        if m.get("status") not in ("done", "incomplete"):
            rows.append(
                [label, "mascot", "-", f"failed: {m.get('status')}", "-", "-", "-", "-", "-", "-"]
            )
            continue
        warm, cold = m["warm_median_s"], m["cold_median_s"]
        nw, nc = len(m["warm_runs_s"]), len(m["cold_runs_s"])
        rows.append(
            [
                label,
                "mascot warm",
                m["settings"],
                f"{_fmt_s(warm)} (n={nw})",
                _fmt_n(m["stats"]["steps"]),
                _fmt_n(m["stats"]["rhs_evaluations"]),
                _fmt_e(m["error"]),
                "-",
                "1",
                "-",
            ]
        )
        rows.append(
            [
                "",
                "mascot cold",
                "new process: import + compile + run",
                f"{_fmt_s(cold)} (n={nc})",
                "",
                "",
                "",
                _fmt_s(m.get("compile_s")),
                "-",
                "1",
            ]
        )
        for b in res["baselines"]:
            rows.append(["", b["method"], *_baseline_cells(b, warm, cold)])
    return rows


def _baseline_cells(b: dict, warm, cold) -> list[str]:
    setup = b.get("setup_s") or 0.0
    comp = b.get("compile_s")
    if "chosen" not in b:
        tried = ", ".join(f"{t['rtol']:g}" for t in b.get("tries", []))
        if b["status"] == "timeout":
            what = f"timeout > {b['cap_s']:g} s"
            where = b.get("timeout_phase", "")
            settings = f"{where}" + (f" (tried rtol {tried})" if tried else "")
            return [
                settings,
                what,
                "-",
                "-",
                "-",
                _fmt_s(comp),
                f"> {b['cap_s'] / warm:.3g}" if warm else "-",
                "-",
            ]
        return [f"tried rtol {tried}", f"{b['status']}", "-", "-", "-", _fmt_s(comp), "-", "-"]
    c = b["chosen"]
    opts = b.get("options") or {}
    settings = f"rtol {c['rtol']:g} atol {c['atol']:g}" + (
        "".join(f", {k}" for k, v in opts.items() if v is True)
    )
    if b["status"] == "inaccurate":
        settings += " (less accurate than mascot at every rtol tried)"
    med = b["median_s"]
    n = len(b["runs_s"])
    timeout_note = ""
    if b["status"] == "timeout":
        timeout_note = f"; later run hit the {b['cap_s']:g} s cap"
    first = (comp or 0.0) + setup + med
    return [
        settings + timeout_note,
        f"{_fmt_s(med)} (n={n})",
        _fmt_n(c.get("steps")),
        _fmt_n(c.get("rhs_evaluations")),
        _fmt_e(c.get("error")),
        _fmt_s((comp or 0.0) + setup) if (comp or setup) else "-",
        f"{med / warm:.3g}" if warm else "-",
        f"{first / cold:.3g}" if cold else "-",
    ]


HEADER = [
    "case",
    "method",
    "settings",
    "wall s (median)",
    "steps",
    "RHS evals",
    "max err x_1",
    "compile/setup s",
    "ratio vs warm",
    "ratio vs cold",
]


def markdown(rows: list[list[str]]) -> str:
    widths = [max(len(r[i]) for r in [HEADER, *rows]) for i in range(len(HEADER))]

    def line(r):
        return "| " + " | ".join(c.ljust(w) for c, w in zip(r, widths, strict=True)) + " |"

    out = [line(HEADER), "|" + "|".join("-" * (w + 2) for w in widths) + "|"]
    out += [line(r) for r in rows]
    return "\n".join(out)


def _orders_only(out_path: Path, quick: bool, cap: float, log) -> int:
    """Measure the compile time per order and put it into `out_path`, keeping the cases a
    full run wrote there (replaced atomically: an interrupted run leaves the file as it was)."""
    results = json.loads(out_path.read_text()) if out_path.exists() else {}
    log("compile time by order m (3 agents on a ring)")
    results["compile_by_order"] = compile_by_order(quick, 3 * cap, log)
    results["compile_by_order_measured"] = time.strftime("%Y-%m-%d %H:%M:%S")
    write_json(out_path, results, indent=1, strip=ROOT)
    print()
    print(order_table(results["compile_by_order"]))
    print(f"\nwritten {out_path}")
    return 0


def order_table(rows: list[dict]) -> str:
    out = [
        "| m | agents | import s | first simulate s | later simulates s | compile s |",
        "|---|---|---|---|---|---|",
    ]
    for r in rows:
        out.append(
            f"| {r['m']} | {r['n']} | {_fmt_s(r['import_s'])} | {_fmt_s(r['first_s'])} | "
            f"{' / '.join(_fmt_s(x) for x in r.get('later_s') or []) or '-'} | "
            + (
                _fmt_s(r["compile_s"])
                if r["compile_s"] is not None
                else f"{r['status']}" + (f" > {r.get('cap_s'):g} s" if r.get("cap_s") else "")
            )
            + " |"
        )
    return "\n".join(out)


# ---------------------------------------------------------------------------------------------


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument(
        "--quick",
        action="store_true",
        help="smoke run: short horizons, one repetition, short ladder",
    )
    ap.add_argument("--cases", nargs="+", choices=list(CASES), default=list(CASES))
    ap.add_argument("--methods", nargs="+", choices=list(BASELINES), default=list(BASELINES))
    ap.add_argument("--out", default=str(HERE / "results.json"))
    ap.add_argument("--cold-runs", type=int, default=None, help="fresh mascot processes (5)")
    ap.add_argument("--reps", type=int, default=None, help="repetitions per measurement (5)")
    ap.add_argument(
        "--cap",
        type=float,
        default=None,
        help="wall-clock cap per run of a baseline, seconds (300)",
    )
    ap.add_argument(
        "--ladder",
        type=float,
        nargs="+",
        default=None,
        help=f"baseline rtols to try, loosest first {LADDER}",
    )
    ap.add_argument("--no-orders", action="store_true", help="skip the compile time per order")
    ap.add_argument(
        "--orders-only",
        action="store_true",
        help="only the compile time per order, replacing that entry of --out (the rest kept)",
    )
    ap.add_argument(
        "--references-only", action="store_true", help="compute (and cache) the references only"
    )
    args = ap.parse_args(argv)
    quick = args.quick
    cold_runs = args.cold_runs or (1 if quick else 5)
    reps = args.reps or (1 if quick else 5)
    cap = args.cap or (60.0 if quick else 300.0)
    ladder = tuple(args.ladder) if args.ladder else (LADDER[:4] if quick else LADDER)

    def log(msg):
        print(msg, flush=True)

    snapshot_mascot()
    try:
        return _run(args, quick, cold_runs, reps, cap, ladder, log)
    finally:
        for snap in _SNAPSHOT:
            shutil.rmtree(snap, ignore_errors=True)


def _run(args, quick, cold_runs, reps, cap, ladder, log) -> int:
    if args.orders_only:
        return _orders_only(Path(args.out), quick, cap, log)
    command = "python benchmarks/run.py " + " ".join(sys.argv[1:])
    results = {
        "command": command.strip(),
        "quick": quick,
        "started": time.strftime("%Y-%m-%d %H:%M:%S"),
        "machine": machine(),
        "source": _source_info(),
        "load_average_start": os.getloadavg(),
        "settings": {
            "cold_runs": cold_runs,
            "reps": reps,
            "cap_s": cap,
            "ladder": ladder,
            "atol_ratio": ATOL_RATIO,
            "reference": "SciPy Radau rtol {:g} atol {:g}".format(
                *((QUICK_REF_RTOL, QUICK_REF_ATOL) if quick else (REF_RTOL, REF_ATOL))
            ),
            "grid_dt": 0.05,
            "long_run_s": 30.0,
        },
        "cases": {},
    }
    out_path = Path(args.out)

    def save():
        write_json(out_path, results, indent=1, strip=ROOT)

    for key in args.cases:
        case = CASES[key]
        t1 = case.horizon(quick)
        log(case.label + (f" [quick: t1 = {t1:g}]" if quick else ""))
        ref = reference(case, quick, log)
        log(
            f"  reference: {ref['method']} ({'cached' if ref['cached'] else _fmt_s(ref['wall'])} "
            f"{'' if ref['cached'] else 's'})"
        )
        if args.references_only:
            continue
        res = {"t1": t1, "reference": ref, "baselines": []}
        results["cases"][key] = res
        m = mascot_runs(case, quick, ref["path"], cold_runs, reps, 3 * cap, log)
        res["mascot"] = m
        save()
        if m.get("status") not in ("done", "incomplete"):
            continue
        log(
            f"  mascot: warm {_fmt_s(m['warm_median_s'])} s, cold {_fmt_s(m['cold_median_s'])} s, "
            f"error {_fmt_e(m['error'])}, {m['stats']['steps']} steps"
        )
        target = m["error"] if m["status"] == "done" else None
        for name in args.methods:
            b = baseline_runs(case, quick, ref["path"], name, target, reps, cap, ladder)
            res["baselines"].append(b)
            save()
            cells = _baseline_cells(b, m["warm_median_s"], m["cold_median_s"])
            log(f"  {name}: {cells[1]} | {cells[0]} | err {cells[4]} | ratio {cells[6]}")
    if args.references_only:
        return 0
    if not args.no_orders:
        log("compile time by order m (3 agents on a ring)")
        results["compile_by_order"] = compile_by_order(quick, 3 * cap, log)
    results["load_average_end"] = os.getloadavg()
    results["finished"] = time.strftime("%Y-%m-%d %H:%M:%S")
    save()
    mi = results["machine"]
    print()
    print(
        f"machine: {mi.get('cpu')}, {mi['cores']} cores, {mi.get('memory_gib')} GiB, "
        f"Python {mi['python']}, jax {mi['jax']} ({mi['jax_backend']}), diffrax {mi['diffrax']},"
        f" scipy {mi['scipy']}; load average {results['load_average_start'][0]:.1f} at start"
    )
    print(markdown(table_rows(results)))
    if "compile_by_order" in results:
        print()
        print(order_table(results["compile_by_order"]))
    print(f"\nwritten {out_path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
