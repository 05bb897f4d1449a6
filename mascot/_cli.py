"""The ``mascot`` command line: a thin layer over the public API.

Exit codes: 0 success; 1 an assumption of the paper fails (``check``); 2 invalid input;
3 the simulation diverged (partial results written, marked ``complete = false``); 130 interrupted.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Any

EXIT_OK, EXIT_ASSUMPTION, EXIT_INPUT, EXIT_DIVERGED, EXIT_INTERRUPTED = 0, 1, 2, 3, 130


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="mascot",
        description="Distributed adaptive consensus of uncertain nonlinear agents "
        "(Wang, Wang, Ding & Ji): simulate the paper's cases or your own scenario files.",
    )
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")
    r = sub.add_parser("reproduce", help="run the paper's three simulation cases")
    r.add_argument("--out", default="results", help="output folder (default: results)")
    r.add_argument("--t1", type=float, default=30.0, help="final time in s (default: 30)")
    r.add_argument("--seed", type=int, default=0, help="seed of the random initial values")
    r.add_argument("--cases", nargs="+", metavar="CASE", help="a subset of the cases to run")
    r.add_argument("--force", action="store_true", help="replace existing results")
    r.add_argument("--quiet", action="store_true", help="no progress display")
    run = sub.add_parser("run", help="simulate a scenario file")
    run.add_argument("scenario", help="the scenario TOML file")
    run.add_argument("--out", required=True, help="output folder")
    run.add_argument("--force", action="store_true", help="replace existing results")
    run.add_argument("--quiet", action="store_true", help="no progress display")
    return p


def _console():
    from rich.console import Console

    return Console(stderr=True, highlight=False)


class _Progress:
    """A progress bar over simulated time on stderr (silent when ``quiet`` or not a terminal)."""

    def __init__(self, label: str, t1: float, quiet: bool):
        self.quiet = quiet
        self.start = time.perf_counter()
        if quiet:
            return
        from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

        self.bar = Progress(
            TextColumn(f"[bold]{label}[/]"),
            BarColumn(),
            TextColumn("t = {task.completed:.2f} / {task.total:g} s"),
            TimeElapsedColumn(),
            console=_console(),
            transient=False,
        )
        self.task = self.bar.add_task(label, total=t1)
        self.bar.start()

    def __call__(self, t: float, t1: float) -> None:
        if not self.quiet:
            self.bar.update(self.task, completed=t)

    def close(self) -> None:
        if not self.quiet:
            self.bar.stop()


def _simulate_and_write(scenario, out: Path, *, force: bool, quiet: bool, extra: dict[str, Any]):
    """Simulate ``scenario`` and write its results into ``out``. Returns (metrics, complete)."""
    from ._io import check_output_dir, write_results
    from ._metrics import metrics as compute_metrics
    from ._plot import figures_for
    from ._version import __version__

    check_output_dir(out, force=force)
    started = time.perf_counter()
    progress = _Progress(scenario.name, scenario.t1, quiet)
    try:
        result = scenario.simulate(progress=progress, throw=False)
    finally:
        progress.close()
    ds = result.to_xarray()
    text = scenario.to_toml()
    ds.attrs.update({"scenario": text, "mascot_version": __version__, "case": scenario.name})
    summary = compute_metrics(result, dataset=ds)
    ds.attrs["settling_band"] = summary["settling_band"]
    topo = scenario.network.topology
    figures = figures_for(ds, n=topo.n, edges=topo.edges(), roots=topo.roots)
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
    import matplotlib.pyplot as plt

    for fig in figures.values():
        plt.close(fig)
    return summary, result


def _summary_table(rows: list[dict[str, Any]]) -> None:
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
        table.add_column(col, justify="right" if col != "case" else "left")
    for r in rows:
        st = r["settling_time"]
        table.add_row(
            r["name"],
            f"{r['spread_final']:.3e}",
            "never" if st is None else f"{st:.2f}",
            f"{r['peak_abs_u_max']:.3e}",
            str(r["solver"]["accepted_steps"]),
            f"{r['total_wall_time_s']:.1f}",
            "ok" if r["complete"] else "DIVERGED",
        )
    from rich.console import Console

    Console(highlight=False).print(table)


def _cmd_reproduce(args) -> int:
    from ._cases import PAPER_CASES, paper_scenario
    from ._errors import MascotError

    cases = args.cases or list(PAPER_CASES)
    for c in cases:
        if c not in PAPER_CASES:
            raise MascotError(f"--cases: unknown case {c!r}; one of {', '.join(PAPER_CASES)}")
    if not (args.t1 > 0 and args.t1 < float("inf")):
        raise MascotError(f"--t1 must be a positive finite time in seconds, got {args.t1}")
    if args.seed < 0:
        raise MascotError(f"--seed must be >= 0, got {args.seed}")
    from ._io import check_output_dir

    out = Path(args.out)
    for c in cases:
        check_output_dir(out / c, force=args.force)
    rows, status = [], EXIT_OK
    for c in cases:
        scenario = paper_scenario(c, t1=args.t1, seed=args.seed)
        summary, result = _simulate_and_write(
            scenario, out / c, force=args.force, quiet=args.quiet, extra={"case_name": c}
        )
        rows.append(summary)
        if not result.complete:
            _console().print(f"mascot: {c}: {result.message}")
            status = EXIT_DIVERGED
    _summary_table(rows)
    _console().print(f"results written to {out}/")
    return status


def _cmd_run(args) -> int:
    from ._scenario._spec import load_scenario

    scenario = load_scenario(args.scenario)
    summary, result = _simulate_and_write(
        scenario,
        Path(args.out),
        force=args.force,
        quiet=args.quiet,
        extra={"scenario_file": str(args.scenario)},
    )
    _summary_table([summary])
    if not result.complete:
        _console().print(f"mascot: {result.message}")
        return EXIT_DIVERGED
    return EXIT_OK


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    from ._errors import MascotError

    try:
        return {"reproduce": _cmd_reproduce, "run": _cmd_run}[args.command](args)
    except MascotError as err:
        print(f"mascot: error: {err}", file=sys.stderr)
        return EXIT_INPUT
    except KeyboardInterrupt:
        print(
            "mascot: interrupted; results written so far are complete, nothing half-written",
            file=sys.stderr,
        )
        return EXIT_INTERRUPTED


if __name__ == "__main__":
    sys.exit(main())
