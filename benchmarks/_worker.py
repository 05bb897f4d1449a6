"""One measurement in its own process: `python benchmarks/_worker.py JOB.json`.

The harness (`run.py`) starts a worker per measurement so that it can stop one that runs past
its wall-clock cap, and so that compiled code of one method never warms another. A worker
writes its progress to `job["state"]` (JSON, replaced atomically) after every phase: the
harness reads what finished even when it had to stop the worker.

Job kinds: `reference` (SciPy Radau at rtol 1e-10), `scipy` (solve_ivp BDF / LSODA),
`diffrax` (Tsit5 / Kvaerno5), `compile_order` (mascot's compile time for one order m).
mascot's own cold and warm runs are a `python -c` program (see `run.py`), not a worker.
"""

from __future__ import annotations

import json
import math
import os
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.append(str(ROOT))  # after PYTHONPATH: the run's frozen copy of mascot comes first

import numpy as np  # noqa: E402

from benchmarks import baselines  # noqa: E402
from benchmarks.cases import CASES, build_scenario, grid, max_error  # noqa: E402

LONG_RUN_S = 30.0  # a run longer than this is not repeated
REPEAT_BUDGET_S = 150.0  # stop repeating once the runs so far took this long (>= 3 runs)


class State:
    def __init__(self, path: str):
        self.path = path
        self.data: dict = {"status": "running", "runs": []}

    def phase(self, name: str) -> None:
        self.data["phase"] = name
        self.data["phase_started"] = time.time()
        self.write()

    def write(self) -> None:
        tmp = self.path + ".tmp"
        with open(tmp, "w") as fh:
            json.dump(self.data, fh, default=_jsonable)
        os.replace(tmp, self.path)


def _jsonable(v):
    if isinstance(v, np.generic):
        return v.item()
    if isinstance(v, np.ndarray):
        return v.tolist()
    raise TypeError(type(v))


def _problem(job):
    case = CASES[job["case"]]
    t1 = case.horizon(job["quick"])
    sc = build_scenario(case, t1)
    P = baselines.problem_from_scenario(sc)
    if P.m >= 3:  # the SymPy derivation: this baseline's analogue of compiling
        st_setup = baselines.sympy_controller(P).derive_seconds
        job["_setup_s"] = st_setup
    return case, t1, P


def _keep_repeating(walls: list[float], reps: int) -> bool:
    if len(walls) >= reps or walls[-1] > LONG_RUN_S:
        return False
    return not (len(walls) >= 3 and sum(walls) > REPEAT_BUDGET_S)


# ---------------------------------------------------------------------------------------------


def job_reference(job, st: State):
    """SciPy Radau at rtol 1e-10, atol 1e-12, on the plain right-hand side (the jax.numpy
    version, jit-compiled, with its exact Jacobian by forward-mode differentiation)."""
    import jax

    jax.config.update("jax_enable_x64", True)
    from scipy.integrate import solve_ivp

    case, t1, P = _problem(job)
    f = baselines.jax_rhs(P)
    fj = jax.jit(f)
    jj = jax.jit(jax.jacfwd(f, argnums=1))
    y0 = P.y0()

    def fun(t, y):
        return np.asarray(fj(t, y))

    def jac(t, y):
        return np.asarray(jj(t, y))

    fun(0.0, y0), jac(0.0, y0)
    ts = grid(t1)
    st.phase("integrate")
    start = time.perf_counter()
    sol = solve_ivp(
        fun, (0.0, t1), y0, method="Radau", rtol=job["rtol"], atol=job["atol"], jac=jac, t_eval=ts
    )
    wall = time.perf_counter() - start
    if sol.status != 0:
        raise RuntimeError(f"reference integration failed: {sol.message}")
    np.savez(job["out"], ts=ts, x1=sol.y[P.x1_index()], wall=wall)
    st.data.update(
        wall=wall,
        nfev=int(sol.nfev),
        njev=int(sol.njev),
        nlu=int(sol.nlu),
        method="Radau",
        rtol=job["rtol"],
        atol=job["atol"],
    )


def _load_ref(job):
    return np.load(job["ref"])["x1"]


def _ladder(job, st: State, run_once, extra: dict | None = None):
    """Tune, then time. For each rtol of `job["ladder"]` (loosest first) run once; the first
    whose error is at most `job["target"]` (mascot's error) is the chosen setting and is run
    again up to `job["reps"]` times. `run_once(rtol, atol) -> (wall, info)`."""
    tries = st.data.setdefault("tries", [])
    chosen = None
    ladder = list(job["ladder"])
    target = job.get("target")
    k = 0
    while k < len(ladder):
        rtol = ladder[k]
        atol = rtol * job["atol_ratio"]
        st.phase(f"try rtol={rtol:g}")
        wall, info = run_once(rtol, atol)
        info.update(rtol=rtol, atol=atol, wall=wall)
        tries.append(info)
        st.write()
        if info["success"] and (target is None or info["error"] <= target):
            chosen = info
            break
        # errors shrink about in proportion to rtol: skip the decades that cannot be enough
        # (floor, so that no setting that might be enough is skipped)
        skip = 1
        if info["success"] and target and info["error"] > 0:
            skip = max(1, int(math.floor(math.log10(info["error"] / target))))
        k = min(k + skip, len(ladder) - 1) if k < len(ladder) - 1 else k + 1
    if chosen is None:
        # none as accurate as mascot: report the most accurate one that finished
        done = [t for t in tries if t["success"]]
        st.data["status"] = "inaccurate" if done else "failed"
        if done:
            chosen = min(done, key=lambda t: t["error"])
    if chosen is None:
        return
    st.data["chosen"] = chosen
    walls = [chosen["wall"]] if chosen is tries[-1] else []
    if not walls:
        st.phase("rerun chosen")
        walls.append(run_once(chosen["rtol"], chosen["atol"])[0])
    st.data["runs"] = walls
    st.write()
    while _keep_repeating(walls, job["reps"]):
        st.phase(f"run {len(walls) + 1}")
        walls.append(run_once(chosen["rtol"], chosen["atol"])[0])
        st.data["runs"] = walls
        st.write()


def job_scipy(job, st: State):
    from scipy.integrate import solve_ivp

    case, t1, P = _problem(job)
    ref = _load_ref(job)
    f = baselines.numpy_rhs(P)
    y0 = P.y0()
    ts = grid(t1)
    # BDF: a vectorised right-hand side makes its finite-difference Jacobian one call
    opts = {"vectorized": True} if job["method"] == "BDF" else {}
    st.data["options"] = opts
    st.data["setup_s"] = job.get("_setup_s")
    f(0.0, y0)

    def run_once(rtol, atol):
        start = time.perf_counter()
        sol = solve_ivp(
            f, (0.0, t1), y0, method=job["method"], rtol=rtol, atol=atol, dense_output=True, **opts
        )
        wall = time.perf_counter() - start
        ok = sol.status == 0
        info = {
            "success": ok,
            "message": sol.message,
            "steps": len(sol.t) - 1,
            "rhs_evaluations": int(sol.nfev),
            "jacobian_evaluations": int(sol.njev),
            "lu_decompositions": int(sol.nlu),
        }
        info["error"] = max_error(sol.sol(ts)[P.x1_index()], ref) if ok else None
        return wall, info

    _ladder(job, st, run_once)


def job_diffrax(job, st: State):
    import jax

    jax.config.update("jax_enable_x64", True)
    import diffrax
    import jax.numpy as jnp

    case, t1, P = _problem(job)
    ref = _load_ref(job)
    f = baselines.jax_rhs(P)
    y0 = jnp.asarray(P.y0())
    ts = grid(t1)
    solver = {"Tsit5": diffrax.Tsit5, "Kvaerno5": diffrax.Kvaerno5}[job["solver"]]()
    term = diffrax.ODETerm(lambda t, y, args: f(t, y))
    saveat = diffrax.SaveAt(ts=jnp.asarray(ts))
    st.data["setup_s"] = job.get("_setup_s")

    def solve(y, rtol, atol):
        # the tolerances are traced: one compilation serves the whole ladder
        ctrl = diffrax.PIDController(rtol=rtol, atol=atol)
        sol = diffrax.diffeqsolve(
            term,
            solver,
            0.0,
            t1,
            None,
            y,
            saveat=saveat,
            stepsize_controller=ctrl,
            max_steps=job["max_steps"],
            throw=False,
        )
        ok = sol.result == diffrax.RESULTS.successful
        hit_max = sol.result == diffrax.RESULTS.max_steps_reached
        return sol.ys, ok, hit_max, sol.stats

    st.phase("compile")
    start = time.perf_counter()
    r0 = jnp.asarray(1e-6)
    compiled = jax.jit(solve).lower(y0, r0, r0).compile()
    st.data["compile_s"] = time.perf_counter() - start
    st.write()

    def run_once(rtol, atol):
        start = time.perf_counter()
        ys, ok, hit_max, stats = jax.block_until_ready(
            compiled(y0, jnp.asarray(rtol), jnp.asarray(atol))
        )
        wall = time.perf_counter() - start
        ok = bool(ok)
        steps = int(stats["num_steps"])
        info = {
            "success": ok,
            "message": "" if ok else ("max_steps reached" if bool(hit_max) else "failed"),
            "steps": steps,
            "accepted_steps": int(stats["num_accepted_steps"]),
            "rejected_steps": int(stats["num_rejected_steps"]),
            # Tsit5 is FSAL: 6 new evaluations per attempted step (+3 at the start, with the
            # initial step-size selection); diffrax does not count Kvaerno5's Newton iterations
            "rhs_evaluations": 6 * steps + 3 if job["solver"] == "Tsit5" else None,
        }
        info["error"] = max_error(np.asarray(ys)[:, P.x1_index()].T, ref) if ok else None
        return wall, info

    _ladder(job, st, run_once)


def job_compile_order(job, st: State):
    """mascot's compile time for a small network of order m: the first simulate minus the
    faster of two more (the second call can still compile the dataset's signals, which a
    first call that ends before its second loop leaves for it)."""
    t0 = time.perf_counter()
    import mascot

    st.data["import_s"] = time.perf_counter() - t0
    m = job["m"]
    n = 3
    fns = [lambda x: jnp_cos(x[:1])] + [
        (lambda x, l=l: x[l - 2 : l - 1] * jnp_sin(x[l - 1 : l])) for l in range(2, m + 1)
    ]
    reg = mascot.FunctionRegressor(fns, dim=1)
    agents = [
        mascot.Agent(
            reg,
            gains=[1.0] * (m - 1) + [(-1) ** i * (0.5 + 0.1 * i)],
            theta=[1.0 - 0.1 * i],
            disturbance=mascot.Sinusoid([0.1] * m),
        )
        for i in range(1, n + 1)
    ]
    net = mascot.Network(
        mascot.Topology.ring(n),
        agents,
        mascot.BacksteppingDesign(c=3.0, mu=0.5, rho=1.0),
        mascot.ReferenceGenerator(mascot.binomial_lambda(m)),
    )
    x0 = np.array([[0.5 * (-1) ** i] + [0.0] * (m - 1) for i in range(n)])
    times = []
    for _ in range(3):
        st.phase(f"simulate {len(times) + 1}")
        start = time.perf_counter()
        r = mascot.simulate(net, job["t1"], x0, throw=False)
        times.append(time.perf_counter() - start)
        st.data["runs"] = times
        st.data.update(steps=r.stats["steps"], complete=bool(r.complete))
        st.write()
    st.data["compile_s"] = times[0] - min(times[1:])


def jnp_cos(x):
    import jax.numpy as jnp

    return jnp.cos(x)


def jnp_sin(x):
    import jax.numpy as jnp

    return jnp.sin(x)


def main():
    job = json.loads(Path(sys.argv[1]).read_text())
    st = State(job["state"])
    st.data["job"] = {k: v for k, v in job.items() if k not in ("state",)}
    st.write()
    try:
        st.phase("setup")
        JOBS[job["kind"]](job, st)
    except Exception as err:  # reported to the harness, which records it
        import traceback

        st.data["status"] = "error"
        st.data["error_text"] = f"{type(err).__name__}: {err}"
        st.data["traceback"] = traceback.format_exc()[-3000:]
        st.write()
        sys.exit(1)
    if st.data["status"] == "running":
        st.data["status"] = "done"
    st.data.pop("phase", None)
    st.write()


def mascot_finish(sc, result, cold_s: float, import_s: float, job: dict) -> None:
    """The tail of the cold mascot process: record the cold run, then repeat the same call in
    the same process (warm runs)."""
    import mascot

    st = State(job["state"])
    st.data["job"] = job
    st.data["mascot_file"] = mascot.__file__
    ref = _load_ref(job)
    ts = grid(sc.t1)
    same_grid = result.ts.shape == ts.shape and np.allclose(result.ts, ts, rtol=0, atol=1e-12)
    x1 = result.x[..., 0].T if same_grid else np.full(ref.shape, np.nan)
    st.data.update(
        cold_s=cold_s,
        import_s=import_s,
        complete=bool(result.complete),
        message=result.message,
        error=max_error(x1, ref) if result.complete else None,
        stats=dict(result.stats),
        solver={"rtol": sc.solver.rtol, "atol": sc.solver.atol, "label": sc.solver.label},
    )
    st.write()
    walls = []
    while job["warm_runs"] > 0:
        st.phase(f"warm {len(walls) + 1}")
        start = time.perf_counter()
        r = sc.simulate(throw=False)
        walls.append(time.perf_counter() - start)
        st.data["warm_runs"] = walls
        st.data["warm_stats"] = dict(r.stats)
        st.write()
        if not _keep_repeating(walls, job["warm_runs"]):
            break
    st.data["status"] = "done"
    st.data.pop("phase", None)
    st.write()


def job_reference_mascot(job, st: State):
    """Fallback reference: mascot itself at rtol 1e-10 (used only where Radau is too slow)."""
    import mascot

    case = CASES[job["case"]]
    t1 = case.horizon(job["quick"])
    sc = build_scenario(case, t1)
    st.phase("integrate")
    start = time.perf_counter()
    r = mascot.simulate(
        sc.network,
        sc.t1,
        sc.x0,
        xi0=sc.xi0,
        ts=grid(t1),
        solver=mascot.RosenbrockW(rtol=job["rtol"], atol=job["atol"], max_steps=20_000_000),
        throw=False,
    )
    wall = time.perf_counter() - start
    if not r.complete:
        raise RuntimeError(r.message)
    np.savez(job["out"], ts=grid(t1), x1=r.x[..., 0].T, wall=wall)
    st.data.update(
        wall=wall,
        method="mascot RosenbrockW",
        rtol=job["rtol"],
        atol=job["atol"],
        steps=r.stats["steps"],
    )


JOBS = {
    "reference": job_reference,
    "reference_mascot": job_reference_mascot,
    "scipy": job_scipy,
    "diffrax": job_diffrax,
    "compile_order": job_compile_order,
}

if __name__ == "__main__":
    main()
