"""`mascot ensemble`: many members of one scenario file, in vectorised batches on every core."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

from ._common import EXIT_DIVERGED, EXIT_OK, Progress, console, members, seed
from ._run import _output_options, settling_band


def add_parsers(sub) -> None:
    """Add the `ensemble` command to the subparsers `sub`."""
    e = sub.add_parser(
        "ensemble",
        help="simulate many members of a scenario file (its random initial values redrawn)",
    )
    e.add_argument("scenario", help="the scenario TOML file (with random initial values)")
    e.add_argument("--members", type=members, required=True, help="number of members B")
    e.add_argument("--seed", type=seed, default=0, help="seed of the members' draws (default 0)")
    e.add_argument("--out", required=True, help="output folder")
    e.add_argument("--force", action="store_true", help="replace existing results")
    e.add_argument("--quiet", action="store_true", help="no progress display")
    _output_options(e, figures=False)
    e.set_defaults(handler=cmd_ensemble)


def _summary_line(summary: dict[str, Any]) -> str:
    def q(name: str) -> str:
        d = summary[name]
        if d["q50"] is None:
            return f"{name}: -"
        return f"{name}: median {d['q50']:.3g} (5-95 %: {d['q05']:.3g} .. {d['q95']:.3g})"

    return (
        f"{summary['completed']} of {summary['members']} members completed "
        f"(success rate {summary['success_rate']:.1%}); {q('final_spread')}; {q('peak_abs_u')}"
    )


def _settling_quantiles(result, band) -> tuple[dict[str, float | None], int]:
    """The quantiles over the completed members of the settling time in `band` (over those
    that settle), and how many settle."""
    import numpy as np

    from .._ensemble_result import QUANTILES, _quantiles
    from .._metrics import settling_time

    times = []
    for r in result.members:
        if not r.complete or r.ts.size == 0:
            continue
        width = band.rel_band * float(r.spread[0]) if band.band is None else band.band
        st = settling_time(r.ts, r.spread, width)
        times.append(np.nan if st is None else st)
    times = np.asarray(times, dtype=float)
    return _quantiles(times, QUANTILES), int(np.sum(np.isfinite(times)))


def cmd_ensemble(args) -> int:
    """`mascot ensemble`: the members' dataset, summary and spread figure into `--out`; exit 3
    when a member did not complete."""
    from .._ensemble import simulate_ensemble
    from .._io import check_output_dir, write_results
    from .._plot import plot_ensemble_spread
    from .._runtime import _xla
    from .._scenario._members import scenario_members
    from .._version import __version__

    _xla.use_every_core()  # before anything starts JAX's backends: one worker per core
    band = settling_band(args.settling_band)
    out = Path(args.out)
    check_output_dir(out, force=args.force, option="--force", inputs=[args.scenario])
    scenario, x0s, xi0s = scenario_members(args.scenario, members=args.members, seed=args.seed)
    text = Path(args.scenario).read_text(encoding="utf-8")
    started = time.perf_counter()
    progress = Progress(f"{scenario.name} x {args.members}", scenario.t1, args.quiet)
    try:
        result = simulate_ensemble(
            scenario.network,
            scenario.t1,
            x0s,
            xi0=xi0s,
            ts=scenario.ts,
            solver=scenario.solver,
            **scenario.conditions,
            seed=args.seed,
            progress=progress,
        )
    finally:
        progress.close()
    ds = result.to_xarray(scenario=scenario)
    ds.attrs.update(
        {"scenario": text, "mascot_version": __version__, "name": scenario.name, "seed": args.seed}
    )
    summary = result.summary()
    summary["settling_time"], summary["settled"] = _settling_quantiles(result, band)
    summary["settling_band_rule"] = band.rule
    summary.update(
        {
            "name": scenario.name,
            "scenario_file": str(args.scenario),
            "t1": scenario.t1,
            "seed": args.seed,
            "member_draws": "member b draws from numpy.random.default_rng([seed, b])",
            "mascot_version": __version__,
            "total_wall_time_s": time.perf_counter() - started,
        }
    )
    figure = plot_ensemble_spread(ds)
    write_results(
        out,
        dataset=ds,
        metrics=summary,
        scenario_text=text,
        figures={"ensemble_spread": figure},
        force=args.force,
        complete=True,
    )
    if args.report:
        from .._report import write_report

        write_report(out)
    console().print(_summary_line(summary))
    elapsed = time.perf_counter() - started  # the simulation, the dataset and the writing
    console().print(f"results written to {out}/ ({elapsed:.1f} s, writing included)")
    return EXIT_OK if summary["completed"] == summary["members"] else EXIT_DIVERGED
