"""`mascot sweep`: a sweep file's points on Dask distributed (a `LocalCluster` by default)."""

from __future__ import annotations

import sys
import time
from pathlib import Path

from .._keypath import escape
from ._common import EXIT_DIVERGED, EXIT_OK, console


def add_parsers(sub) -> None:
    """Add the `sweep` command to the subparsers `sub`."""
    s = sub.add_parser(
        "sweep",
        help="run a sweep file's points (axes over scenario keys) on Dask distributed",
    )
    s.add_argument("sweep", help="the sweep TOML file (docs/sweep.md)")
    s.add_argument("--out", required=True, help="output folder (resumed when run again)")
    s.add_argument(
        "--scheduler", help="address of a running Dask scheduler (default: a LocalCluster)"
    )
    s.add_argument(
        "--workers", type=int, help="worker processes of the LocalCluster (default: the cores)"
    )
    s.add_argument("--force", action="store_true", help="start again in a folder of another sweep")
    s.add_argument("--best", metavar="METRIC", help="print the best points by this kept metric")
    s.add_argument("--quiet", action="store_true", help="no progress display")
    s.add_argument("--report", action="store_true", help="also write a self-contained report.html")
    s.set_defaults(handler=cmd_sweep)


def cmd_sweep(args) -> int:
    """`mascot sweep`: `sweep.nc`, `sweep.json` and the figures into `--out`; exit 3 when a
    point has a run that did not complete."""
    from .._errors import MascotError
    from .._sweep._run import EXTRA, _prepare
    from .._sweep._spec import load_sweep

    try:
        import distributed  # noqa: F401
    except ImportError:
        raise MascotError(EXTRA) from None
    if args.workers is not None and args.workers < 1:
        raise MascotError(f"--workers must be >= 1, got {args.workers}")
    spec = load_sweep(args.sweep)
    if args.best is not None and args.best not in spec.metrics:
        raise MascotError(
            f"--best {args.best}: not a kept metric; one of {', '.join(spec.metrics)}"
        )
    out = Path(args.out).absolute()
    _prepare(out, spec, args.force)  # refuses before a cluster starts
    from .._sweep._plot import best_points, sweep_figures
    from .._sweep._run import sweep

    say = console().print
    client = None
    if args.scheduler:
        import distributed as dd

        try:
            client = dd.Client(args.scheduler, timeout="10s")
        except (OSError, TimeoutError) as err:
            raise MascotError(f"--scheduler {args.scheduler}: cannot connect: {err}") from None
    started = time.perf_counter()
    try:
        ds = sweep(
            spec,
            client=client,
            workers=args.workers,
            out=out,
            force=args.force,
            quiet=args.quiet,
            say=lambda text: print(escape(text), file=sys.stderr),
        )
    finally:
        if client is not None:
            client.close()
    figures = sweep_figures(ds, out)
    complete = int(ds["complete"].sum())
    runs = int(ds["complete"].size)
    elapsed = time.perf_counter() - started
    say(f"{complete} of {runs} runs completed; results written to {out}/ ({elapsed:.1f} s)")
    for path in figures:
        say(f"figure: {path}")
    if args.best is not None:
        say(_best_line(best_points(ds, args.best, 3), args.best))
    if args.report:
        from .._report import write_report

        say(f"report: {write_report(out)}")
    return EXIT_OK if complete == runs else EXIT_DIVERGED


def _best_line(best: list, metric: str) -> str:
    def where(values: dict) -> str:
        return ", ".join(
            f"{k} = {v:.4g}" if isinstance(v, float) else f"{k} = {v}" for k, v in values.items()
        )

    text = "; ".join(
        f"{where(b['values'])}: {metric} {b[metric]:.3g} (success {b['success_rate']:.0%})"
        for b in best
    )
    return f"best by {metric}: {text or 'no point completed'}"
