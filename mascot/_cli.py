"""The ``mascot`` command line: a thin layer over the public API.

Exit codes: 0 success; 1 an assumption of the paper fails (``check``); 2 invalid input;
3 the simulation diverged (partial results written, marked ``complete = false``); 130 interrupted.
"""

from __future__ import annotations

import argparse
import os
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
    r.add_argument("--rtol", type=float, help="solver relative tolerance (default 3e-9)")
    r.add_argument("--atol", type=float, help="solver absolute tolerance (default 1e-10)")
    r.add_argument("--cases", nargs="+", metavar="CASE", help="a subset of the cases to run")
    r.add_argument("--force", action="store_true", help="replace existing results")
    r.add_argument("--quiet", action="store_true", help="no progress display")
    run = sub.add_parser("run", help="simulate a scenario file")
    run.add_argument("scenario", help="the scenario TOML file")
    run.add_argument("--out", required=True, help="output folder")
    run.add_argument("--force", action="store_true", help="replace existing results")
    run.add_argument("--quiet", action="store_true", help="no progress display")
    chk = sub.add_parser(
        "check",
        help="validate a scenario file without simulating and report the paper's assumptions",
    )
    chk.add_argument("scenario", help="the scenario TOML file")
    ini = sub.add_parser("init", help="write a commented scenario template to edit")
    ini.add_argument("file", help="the scenario file to write")
    ini.add_argument(
        "--example",
        default="custom",
        metavar="NAME",
        help="start from a shipped scenario (custom, example1_s1, example1_s2, example2, "
        "third_order, random_network, leader_star; default: custom, a commented template)",
    )
    ini.add_argument("--force", action="store_true", help="replace an existing file")
    from ._cli_ensemble import add_parser

    add_parser(sub)
    return p


def _console():
    from rich.console import Console

    return Console(stderr=True, highlight=False, soft_wrap=True)  # one message, one line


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
    from ._preload import Preload
    from ._version import __version__

    check_output_dir(out, force=force)
    started = time.perf_counter()
    progress = _Progress(scenario.name, scenario.t1, quiet)
    preload = Preload()
    try:
        result = scenario.simulate(progress=progress, throw=False)
    finally:
        progress.close()
        preload.join()
    ds = result.to_xarray()
    text = scenario.to_toml()
    ds.attrs.update({"scenario": text, "mascot_version": __version__, "case": scenario.name})
    summary = compute_metrics(result, dataset=ds)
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
        table.add_column(col, justify="right" if col != "case" else "left", no_wrap=col == "case")
    for r in rows:
        st = r["settling_time"]
        table.add_row(
            r["name"],
            "-" if r["spread_final"] is None else f"{r['spread_final']:.3e}",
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
        scenario = paper_scenario(c, t1=args.t1, seed=args.seed, rtol=args.rtol, atol=args.atol)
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


def _enable_compilation_cache() -> None:
    """Keep compiled programs on disk (``$MASCOT_CACHE_DIR`` or ``~/.cache/mascot/jax``) so that
    later runs of the same kind of network skip JAX compilation. ``MASCOT_CACHE_DIR=off``
    disables it."""
    import os

    import jax

    where = os.environ.get("MASCOT_CACHE_DIR", os.path.join("~", ".cache", "mascot", "jax"))
    if where.lower() in ("off", "0", "none", ""):
        return
    try:
        path = Path(where).expanduser()
        path.mkdir(parents=True, exist_ok=True)
    except OSError:
        return
    jax.config.update("jax_compilation_cache_dir", str(path))
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.5)


def _cmd_check(args) -> int:
    from ._scenario._check import check_scenario

    report = check_scenario(args.scenario)
    sys.stdout.write(report.text)
    return EXIT_OK if report.ok else EXIT_ASSUMPTION


def _cmd_init(args) -> int:
    import os
    import tempfile

    from ._errors import MascotError
    from ._scenario._templates import example_text

    text = example_text(args.example)
    target = Path(args.file)
    if target.is_dir():
        raise MascotError(f"{target}: is a folder; give the path of the scenario file to write")
    if target.exists() and not args.force:
        raise MascotError(f"{target}: exists; choose another name or pass --force to replace it")
    parent = target.parent if str(target.parent) else Path(".")
    if not parent.is_dir():
        raise MascotError(f"{target}: the folder {parent} does not exist")
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=parent)
        try:
            with os.fdopen(fd, "w", encoding="utf-8") as f:
                f.write(text)
            os.replace(tmp, target)
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise
    except OSError as err:
        raise MascotError(f"{target}: cannot write: {err.strerror}") from None
    print(f"wrote {target} (from {args.example}); next: mascot check {target}", file=sys.stderr)
    return EXIT_OK


def _cmd_ensemble(args) -> int:
    from ._cli_ensemble import cmd_ensemble

    return cmd_ensemble(args, _Progress, _console)


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    from ._errors import MascotError

    _enable_compilation_cache()

    try:
        commands = {"reproduce": _cmd_reproduce, "run": _cmd_run}
        commands |= {"check": _cmd_check, "init": _cmd_init, "ensemble": _cmd_ensemble}
        return commands[args.command](args)
    except MascotError as err:
        print(f"mascot: error: {err}", file=sys.stderr)
        return EXIT_INPUT
    except KeyboardInterrupt:
        print(
            "mascot: interrupted; results written so far are complete, nothing half-written",
            file=sys.stderr,
        )
        return EXIT_INTERRUPTED


def entry() -> None:
    """The ``mascot`` command: :func:`main`, then, once every result is written and the output
    streams are flushed, an exit that skips the interpreter's teardown (JAX's backends and
    compiled programs, matplotlib: 0.3-0.5 s after a run that drew its figures). An exception
    that escapes ``main`` takes the ordinary way out, with its traceback."""
    code = main()
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)


if __name__ == "__main__":
    entry()
