"""`mascot reproduce` and `mascot run`: simulate the paper's cases or a scenario file and write
each run's output folder."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

from ._common import EXIT_DIVERGED, EXIT_OK, Progress, console


def add_parsers(sub) -> None:
    """Add the `reproduce` and `run` commands to the subparsers `sub`."""
    r = sub.add_parser("reproduce", help="run the paper's three simulation cases")
    r.add_argument("--out", default="results", help="output folder (default: results)")
    r.add_argument("--t1", type=float, default=30.0, help="final time in s (default: 30)")
    r.add_argument("--seed", type=int, default=0, help="seed of the random initial values")
    r.add_argument("--rtol", type=float, help="solver relative tolerance (default 3e-9)")
    r.add_argument("--atol", type=float, help="solver absolute tolerance (default 1e-10)")
    r.add_argument("--cases", nargs="+", metavar="CASE", help="a subset of the cases to run")
    r.add_argument("--force", action="store_true", help="replace existing results")
    r.add_argument("--quiet", action="store_true", help="no progress display")
    r.set_defaults(handler=cmd_reproduce)
    run = sub.add_parser("run", help="simulate a scenario file")
    run.add_argument("scenario", help="the scenario TOML file")
    run.add_argument("--out", required=True, help="output folder")
    run.add_argument("--force", action="store_true", help="replace existing results")
    run.add_argument("--quiet", action="store_true", help="no progress display")
    run.set_defaults(handler=cmd_run)


def simulate_and_write(scenario, out: Path, *, force: bool, quiet: bool, extra: dict[str, Any]):
    """Simulate `scenario` and write its results into `out`.

    **Arguments:**

    - `scenario`: a [`mascot.Scenario`][].
    - `out`: the output folder.
    - `force`: replace a non-empty `out`.
    - `quiet`: no progress display.
    - `extra`: further keys for `metrics.json`.

    **Returns:** `(summary, result)`: the content of `metrics.json` and the
    [`mascot.SimulationResult`][].
    """
    from .._figures import figures_for
    from .._io import check_output_dir, write_results
    from .._metrics import metrics as compute_metrics
    from .._runtime._preload import Preload
    from .._version import __version__

    check_output_dir(out, force=force, option="--force")
    started = time.perf_counter()
    progress = Progress(scenario.name, scenario.t1, quiet)
    preload = Preload()
    try:
        result = scenario.simulate(progress=progress, throw=False)
    finally:
        progress.close()
        preload.join()
    ds = result.to_xarray()
    text = scenario.to_toml()
    ds.attrs.update({"scenario": text, "mascot_version": __version__, "name": scenario.name})
    summary = compute_metrics(result, dataset=ds).to_dict()
    topo = scenario.network.topology
    if ds.sizes["time"] > 0:
        ds.attrs["settling_band"] = summary["settling_band"]
        figures = figures_for(ds, n=topo.n, edges=topo.edges(), roots=topo.roots)
    else:  # the run failed before its first output time: data and metrics, no figures
        figures = {}
    summary.update(extra)
    summary.update(
        {
            "name": scenario.name,
            "t1": scenario.t1,
            "seed": scenario.seed,
            "random_initial_values": scenario.draws,
            "x0": scenario.x0.tolist(),
            "xi0": result.xi0.tolist(),
            "mascot_version": __version__,
            "wall_time_s": result.stats["wall_time_s"],
            "total_wall_time_s": time.perf_counter() - started,
        }
    )
    write_results(
        out,
        dataset=ds,
        metrics=summary,
        scenario_text=text,
        figures=figures,
        force=force,
        complete=result.complete,
    )
    return summary, result


def summary_table(rows: list[dict[str, Any]]) -> None:
    """Print one row per run (the content of its `metrics.json`) as a table on stdout."""
    from rich.console import Console
    from rich.table import Table

    table = Table(title="mascot: consensus summary")
    for col in (
        "case",
        "final spread",
        "settling time [s]",
        "peak |u|",
        "steps",
        "wall time [s]",
        "status",
    ):
        table.add_column(col, justify="right" if col != "case" else "left", no_wrap=col == "case")
    for r in rows:
        st = r["settling_time"]
        table.add_row(
            r["name"],
            "-" if r["final_spread"] is None else f"{r['final_spread']:.3e}",
            "never" if st is None else f"{st:.2f}",
            f"{r['peak_abs_u_max']:.3e}",
            str(r["solver"]["accepted_steps"]),
            f"{r['total_wall_time_s']:.1f}",
            "ok" if r["complete"] else "DIVERGED",
        )
    Console(highlight=False).print(table)


def cmd_reproduce(args) -> int:
    """`mascot reproduce`: the paper's cases, one output folder each under `--out`."""
    from .._cases import PAPER_CASES, paper_scenario
    from .._errors import MascotError
    from .._io import check_output_dir

    cases = args.cases or list(PAPER_CASES)
    for c in cases:
        if c not in PAPER_CASES:
            raise MascotError(f"--cases: unknown case {c!r}; one of {', '.join(PAPER_CASES)}")
    if not (args.t1 > 0 and args.t1 < float("inf")):
        raise MascotError(f"--t1 must be a positive finite time in seconds, got {args.t1}")
    if args.seed < 0:
        raise MascotError(f"--seed must be >= 0, got {args.seed}")
    out = Path(args.out)
    for c in cases:
        check_output_dir(out / c, force=args.force, option="--force")
    rows, status = [], EXIT_OK
    for c in cases:
        scenario = paper_scenario(c, t1=args.t1, seed=args.seed, rtol=args.rtol, atol=args.atol)
        summary, result = simulate_and_write(
            scenario, out / c, force=args.force, quiet=args.quiet, extra={}
        )
        rows.append(summary)
        if not result.complete:
            console().print(f"mascot: {c}: {result.message}")
            status = EXIT_DIVERGED
    summary_table(rows)
    console().print(f"results written to {out}/")
    return status


def cmd_run(args) -> int:
    """`mascot run`: one scenario file into `--out`."""
    from .._scenario._load import load_scenario

    scenario = load_scenario(args.scenario)
    summary, result = simulate_and_write(
        scenario,
        Path(args.out),
        force=args.force,
        quiet=args.quiet,
        extra={"scenario_file": str(args.scenario)},
    )
    summary_table([summary])
    if not result.complete:
        console().print(f"mascot: {result.message}")
        return EXIT_DIVERGED
    return EXIT_OK
