"""`mascot reproduce` and `mascot run`: simulate the paper's cases or a scenario file and write
each run's output folder."""

from __future__ import annotations

import math
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .._keypath import escape
from ._common import (
    EXIT_DIVERGED,
    EXIT_OK,
    Progress,
    absolute_tolerance,
    positive_float,
    relative_tolerance,
    seed,
)

FIGURE_FORMATS = ("png", "pdf", "svg")
DEFAULT_BAND = "1%"


def _output_options(p, *, figures: bool = True) -> None:
    """The options of every command that writes an output folder."""
    p.add_argument(
        "--settling-band",
        metavar="BAND",
        default=DEFAULT_BAND,
        help="the band of the settling time: an absolute spread (0.01) or a percentage of "
        "the initial spread (1%%; the default)",
    )
    if figures:
        p.add_argument(
            "--format",
            default="png",
            metavar="FORMATS",
            help="figure formats, comma-separated: png, pdf, svg (default: png)",
        )
        p.add_argument("--dpi", default="120", metavar="N", help="PNG resolution (default 120)")
    p.add_argument("--report", action="store_true", help="also write report.html")


def add_parsers(sub) -> None:
    """Add the `reproduce` and `run` commands to the subparsers `sub`."""
    r = sub.add_parser("reproduce", help="run the paper's three simulation cases")
    r.add_argument("--out", default="results", help="output folder (default: results)")
    r.add_argument("--t1", type=positive_float, default=30.0, help="final time in s (default: 30)")
    r.add_argument("--seed", type=seed, default=0, help="seed of the random initial values")
    r.add_argument(
        "--rtol", type=relative_tolerance, help="solver relative tolerance (default 3e-9)"
    )
    r.add_argument(
        "--atol", type=absolute_tolerance, help="solver absolute tolerance (default 1e-10)"
    )
    r.add_argument("--cases", nargs="+", metavar="CASE", help="a subset of the cases to run")
    r.add_argument("--force", action="store_true", help="replace existing results")
    r.add_argument("--quiet", action="store_true", help="no progress display")
    _output_options(r)
    r.set_defaults(handler=cmd_reproduce)
    run = sub.add_parser("run", help="simulate a scenario file")
    run.add_argument("scenario", help="the scenario TOML file")
    run.add_argument("--out", required=True, help="output folder")
    run.add_argument("--t1", type=positive_float, help="final time in s (replaces the file's)")
    run.add_argument("--seed", type=seed, help="seed of the random values (replaces the file's)")
    run.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="replace one value of the file by its key path, e.g. --set design.c=3 "
        "--set graph.n=50 (repeatable; checked like the file)",
    )
    run.add_argument("--force", action="store_true", help="replace existing results")
    run.add_argument("--quiet", action="store_true", help="no progress display")
    _output_options(run)
    run.set_defaults(handler=cmd_run)


@dataclass(frozen=True)
class Band:
    """The settling band of `--settling-band`: an absolute `band`, or `rel_band` times the
    initial spread; `rule` says which, in words."""

    band: float | None
    rel_band: float
    rule: str


def settling_band(text: str) -> Band:
    """The value of `--settling-band`: `0.01` (an absolute spread) or `1%` (a percentage of
    the initial spread, in `(0, 100)`)."""
    from .._errors import MascotError

    raw = str(text).strip()
    hint = (
        "give an absolute spread (e.g. 0.01) or a percentage of the initial spread "
        "(e.g. 1%), greater than 0"
    )
    relative = raw.endswith("%")
    try:
        value = float(raw[:-1] if relative else raw)
    except ValueError:
        raise MascotError(f"--settling-band: {raw!r} is not a number; {hint}") from None
    if relative:
        if not 0 < value < 100:
            raise MascotError(f"--settling-band: {raw} must lie strictly between 0% and 100%")
        return Band(None, value / 100, f"{value:g}% of the initial spread")
    if not (0 < value < math.inf):
        raise MascotError(f"--settling-band: {raw} must be a positive finite spread; {hint}")
    return Band(value, 0.01, f"absolute: {value:g}")


def figure_options(args) -> tuple[tuple[str, ...], int]:
    """The values of `--format` and `--dpi`, checked."""
    from .._errors import MascotError

    formats: list[str] = []
    for item in str(args.format).split(","):
        fmt = item.strip().lower()
        if fmt not in FIGURE_FORMATS:
            raise MascotError(
                f"--format: {item.strip()!r} is not a figure format; give a comma-separated "
                f"list of {', '.join(FIGURE_FORMATS)} (e.g. png,svg)"
            )
        if fmt not in formats:
            formats.append(fmt)
    try:
        dpi = int(str(args.dpi).strip())
    except ValueError:
        raise MascotError(f"--dpi: {args.dpi!r} is not a whole number of dots per inch") from None
    if not 10 <= dpi <= 2400:
        raise MascotError(f"--dpi: {dpi} is out of range; give 10 to 2400 dots per inch")
    return tuple(formats), dpi


def warn(message: str) -> None:
    """Print `mascot: warning: message` on stderr, on one line."""
    print(f"mascot: warning: {escape(message)}", file=sys.stderr)


def note(message: str) -> None:
    """Print `message` on stderr."""
    print(escape(message), file=sys.stderr)


def shortfalls(summary: dict[str, Any]) -> list[str]:
    """Warnings for a run that completed but does not show a claim of Theorem 1: the spread
    never enters the settling band, or (case C2) the outputs have not reached the root's
    `gamma`."""
    from .._metrics import claims

    if not summary.get("complete") or summary.get("final_spread") is None:
        return []
    name, out = summary["name"], []
    band, t_end = summary.get("settling_band"), summary.get("t_final")
    for claim in claims(summary):
        if claim.holds or claim.name == "boundedness":
            continue
        if claim.name == "consensus":
            out.append(
                f"{name}: the output spread never stays within the settling band {band:.3g} "
                f"(final spread {summary['final_spread']:.3g} at t = {t_end:g} s); simulate "
                "longer (--t1) or widen --settling-band"
            )
        else:
            worst = max(summary["final_distance_to_gamma_root"])
            out.append(
                f"{name}: the outputs have not reached the root's gamma = "
                f"{summary['gamma_root']:.6g}: max |y_i - gamma| = {worst:.3g} at t = "
                f"{t_end:g} s, not below the settling band {band:.3g}"
            )
    return out


def status_text(summary: dict[str, Any]) -> str:
    """The status column of the summary table: `ok`, `ok (not settled)`,
    `ok (gamma not reached)` or `DIVERGED`."""
    from .._metrics import claims

    if not summary.get("complete"):
        return "DIVERGED"
    if summary.get("final_spread") is None:
        return "ok"
    missed = {c.name for c in claims(summary) if not c.holds}
    notes = [
        text
        for key, text in (("consensus", "not settled"), ("gamma", "gamma not reached"))
        if key in missed
    ]
    return f"ok ({', '.join(notes)})" if notes else "ok"


def summary_line(summary: dict[str, Any]) -> str:
    """One line on a run: its status, final spread, settling time, peak `|u|` and steps."""
    fs, st = summary.get("final_spread"), summary.get("settling_time")
    spread = "-" if fs is None else f"{fs:.3g}"
    settled = "never settled" if st is None else f"settled at {st:.3g} s"
    band = summary.get("settling_band")
    band_text = "" if band is None else f" (band {band:.3g})"
    return (
        f"{summary['name']}: {status_text(summary)}; final spread {spread}, {settled}"
        f"{band_text}; peak |u| {summary['peak_abs_u_max']:.3g}; "
        f"{summary['solver']['accepted_steps']} steps"
    )


def simulate_and_write(
    scenario,
    out: Path,
    *,
    force: bool,
    quiet: bool,
    extra: dict[str, Any],
    band: Band | None = None,
    formats: tuple[str, ...] = ("png",),
    dpi: int = 120,
    report: bool = False,
):
    """Simulate `scenario` and write its results into `out`.

    **Arguments:**

    - `scenario`: a [`mascot.Scenario`][].
    - `out`: the output folder.
    - `force`: replace a non-empty `out`.
    - `quiet`: no progress display.
    - `extra`: further keys for `metrics.json`.
    - `band`: the settling band (by default 1 % of the initial spread).
    - `formats`, `dpi`: the figure files, as in [`mascot.write_results`][].
    - `report`: also write `report.html` into `out`.

    **Returns:** `(summary, result)`: the content of `metrics.json` and the
    [`mascot.SimulationResult`][].
    """
    from .._figures import figures_for
    from .._io import check_output_dir, write_results
    from .._metrics import metrics as compute_metrics
    from .._runtime._preload import Preload
    from .._version import __version__

    band = settling_band(DEFAULT_BAND) if band is None else band
    check_output_dir(out, force=force, option="--force")
    started = time.perf_counter()
    progress = Progress(scenario.name, scenario.t1, quiet)
    preload = Preload()
    try:
        result = scenario.simulate(progress=progress, throw=False)
    finally:
        progress.close()
        preload.join()
    ds = result.to_xarray(scenario=scenario)
    text = scenario.to_toml()
    ds.attrs.update({"scenario": text, "mascot_version": __version__, "name": scenario.name})
    summary = compute_metrics(result, dataset=ds, band=band.band, rel_band=band.rel_band).to_dict()
    summary["settling_band_rule"] = band.rule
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
        formats=formats,
        dpi=dpi,
    )
    if report:
        from .._report import write_report

        write_report(out)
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
            escape(r["name"]),
            "-" if r["final_spread"] is None else f"{r['final_spread']:.3e}",
            "never" if st is None else f"{st:.2f}",
            f"{r['peak_abs_u_max']:.3e}",
            str(r["solver"]["accepted_steps"]),
            f"{r['total_wall_time_s']:.1f}",
            status_text(r),
        )
    Console(highlight=False, markup=False, emoji=False).print(table)


def finish(rows: list[dict[str, Any]], out: Path) -> None:
    """The end of `run` and `reproduce`: the table, each run's warnings, its summary line
    and where the results are."""
    summary_table(rows)
    for r in rows:
        for text in shortfalls(r):
            warn(text)
    for r in rows:
        note(summary_line(r))
    note(f"results written to {out}/")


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
    band = settling_band(args.settling_band)
    formats, dpi = figure_options(args)
    out = Path(args.out)
    for c in cases:
        check_output_dir(out / c, force=args.force, option="--force")
    rows, status = [], EXIT_OK
    for c in cases:
        scenario = paper_scenario(c, t1=args.t1, seed=args.seed, rtol=args.rtol, atol=args.atol)
        summary, result = simulate_and_write(
            scenario,
            out / c,
            force=args.force,
            quiet=args.quiet,
            extra={},
            band=band,
            formats=formats,
            dpi=dpi,
            report=args.report,
        )
        rows.append(summary)
        if not result.complete:
            note(f"mascot: {c}: {result.message}")
            status = EXIT_DIVERGED
    finish(rows, out)
    return status


def load_with_overrides(path: str, assignments: list[tuple[str, str, Any]]):
    """The scenario file `path` with each `(option, key path, value)` of `assignments` put in
    its document before it is validated; an error an assignment causes names its option."""
    from .._errors import ScenarioError
    from .._scenario._load import scenario_from_dict
    from .._scenario._overrides import apply_overrides
    from .._scenario._toml import read_document

    data, _ = read_document(path)
    source = str(path)

    def build(items):
        return scenario_from_dict(
            apply_overrides(data, [(k, v) for _, k, v in items]), source=source
        )

    def problem(err: ScenarioError) -> str:
        text = str(err)
        return text[len(source) + 2 :] if text.startswith(f"{source}: ") else text

    try:
        return build(assignments)
    except ScenarioError as err:
        if not assignments:
            raise
        full = err
    # the assignment to blame: the one whose key path the error names, else the first whose
    # addition makes a valid document invalid
    named = problem(full).split(": ", 1)[0]
    for option, key, _ in reversed(assignments):
        if named == key or named.startswith((f"{key}.", f"{key}[")):
            raise ScenarioError(f"{option}: {problem(full)}") from None
    for k in range(len(assignments) + 1):
        try:
            build(assignments[:k])
        except ScenarioError as err:
            if k == 0:
                raise full from None
            raise ScenarioError(f"{assignments[k - 1][0]}: {problem(err)}") from None
    raise full


def run_assignments(args) -> list[tuple[str, str, Any]]:
    """`(option, key path, value)` for `--t1`, `--seed` and each `--set` of `mascot run`."""
    from .._errors import ScenarioError
    from .._scenario._overrides import parse_assignment

    items: list[tuple[str, str, Any]] = []
    if args.t1 is not None:
        items.append((f"--t1 {args.t1:g}", "t1", args.t1))
    if args.seed is not None:
        items.append((f"--seed {args.seed}", "seed", args.seed))
    for text in args.set:
        try:
            key, value = parse_assignment(text)
        except ScenarioError as err:
            raise ScenarioError(f"--set {escape(text)}: {err}") from None
        items.append((f"--set {escape(text)}", key, value))
    return items


def cmd_run(args) -> int:
    """`mascot run`: one scenario file into `--out`, with `--t1`, `--seed` and `--set` applied
    to its document."""
    band = settling_band(args.settling_band)
    formats, dpi = figure_options(args)
    scenario = load_with_overrides(args.scenario, run_assignments(args))
    out = Path(args.out)
    from .._io import check_output_dir

    check_output_dir(out, force=args.force, option="--force", inputs=[args.scenario])
    summary, result = simulate_and_write(
        scenario,
        out,
        force=args.force,
        quiet=args.quiet,
        extra={"scenario_file": str(args.scenario)},
        band=band,
        formats=formats,
        dpi=dpi,
        report=args.report,
    )
    finish([summary], out)
    if not result.complete:
        note(f"mascot: {result.message}")
        return EXIT_DIVERGED
    return EXIT_OK
